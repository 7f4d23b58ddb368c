import pytest
from hydra import compose, initialize_config_dir

import r900ssl.engine.trainer  # noqa: F401  (stores trainer/schema, which configs/trainer/*.yaml start from)
from r900ssl.cli import CONFIG_DIR


@pytest.fixture
def compose_pretrain():
    """compose("pretrain", overrides) with the repository's configs (no Hydra app, no output dir)."""

    def _compose(*overrides: str):
        with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
            return compose("pretrain", overrides=list(overrides))

    return _compose


@pytest.fixture
def compose_pretrain_as_run():
    """The config ``python -m r900ssl.pretrain <overrides>`` trains with, as a plain resolved dict."""
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf, open_dict

    from r900ssl.pretrain import effective_config

    def _compose(*overrides: str):
        with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
            cfg = compose("pretrain", overrides=list(overrides), return_hydra_config=True)
        HydraConfig.instance().set_config(cfg)  # ${hydra:runtime.choices.trainer} in run_dir
        with open_dict(cfg):
            cfg.pop("hydra")
        cfg = effective_config(cfg)
        out = OmegaConf.to_container(cfg, resolve=True)
        out.pop("hydra", None)
        return out

    return _compose
