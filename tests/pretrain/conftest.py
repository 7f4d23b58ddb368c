import pytest
from hydra import compose, initialize_config_dir

import r900ssl.engine.trainer  # noqa: F401  (stores trainer/schema, which r900ssl/configs/trainer/*.yaml start from)
from r900ssl.cli import CONFIG_DIR


@pytest.fixture
def compose_pretrain():
    """compose("pretrain", overrides) with the repository's configs (no Hydra app, no output dir)."""

    def _compose(*overrides: str):
        with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
            return compose("pretrain", overrides=list(overrides))

    return _compose


@pytest.fixture
def compose_pretrain_as_run(compose_as_run):
    """The config ``python -m r900ssl.pretrain <overrides>`` trains with, as a plain resolved dict."""
    from omegaconf import OmegaConf

    from r900ssl.pretrain import effective_config

    def _compose(*overrides: str):
        return OmegaConf.to_container(effective_config(compose_as_run("pretrain", *overrides)), resolve=True)

    return _compose
