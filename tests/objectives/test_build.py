"""The registry, option checking, and the configs: every config default is the code's default, commented."""

import inspect
from pathlib import Path

import pytest
import yaml
from hydra import compose, initialize_config_dir

from r900ssl.cli import CONFIG_DIR
from r900ssl.data.views import VIEWS
from r900ssl.errors import ConfigError
from r900ssl.objectives import OBJECTIVES, build_objective, load_all
from tests._helpers.objtools import tiny_encoder

NAMES = load_all().names()  # every objective in the package; each has its config file
CONFIGS = Path(CONFIG_DIR) / "objective"


def test_registry_holds_the_papers_objectives_and_each_has_a_config():
    assert {"dino", "mae", "moco_v3"} <= set(NAMES)
    assert sorted(p.stem for p in CONFIGS.glob("*.yaml")) == NAMES
    with pytest.raises(ConfigError, match="unknown objective 'simclr'; choices: " + ", ".join(NAMES)):
        build_objective("simclr", tiny_encoder("vit_tiny"))


def test_unknown_option_fails_with_the_options():
    with pytest.raises(
        ConfigError, match="unknown option 'tau' for objective 'moco_v3'; options: temperature, "
    ):
        build_objective("moco_v3", tiny_encoder("vit_tiny"), tau=0.2)
    with pytest.raises(ConfigError, match="needs an r900ssl.encoders.Encoder, got Linear"):
        import torch

        build_objective("moco_v3", torch.nn.Linear(2, 2))


@pytest.mark.parametrize("name", NAMES)
def test_config_is_the_code_default_and_every_key_is_commented(name):
    text = (CONFIGS / f"{name}.yaml").read_text()
    cfg = yaml.safe_load(text)
    assert cfg.pop("name") == name
    params = inspect.signature(OBJECTIVES.get(name)).parameters
    options = {k: p.default for k, p in params.items() if p.kind is inspect.Parameter.KEYWORD_ONLY}
    assert cfg == options
    for line in text.splitlines():
        if line and not line.startswith("#"):
            assert "#" in line, f"{name}.yaml: uncommented key: {line}"
    assert OBJECTIVES.get(name).views in VIEWS  # a view recipe of r900ssl.data.views (may be another's)


@pytest.mark.parametrize("name", NAMES)
def test_smoke_configs_compose_and_build(name):
    import r900ssl.engine.trainer  # noqa: F401  (stores the trainer schema the pretrain config starts from)

    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base=None):
        cfg = compose("pretrain", [f"objective={name}", "trainer=cpu_smoke", "run_dir=unused"]).objective
    assert cfg.name == name
    objective = build_objective(cfg.name, tiny_encoder("vit_tiny"), **cfg)
    assert objective.views in VIEWS
    if name in ("dino", "mae", "moco_v3"):  # the paper's objectives each have their own recipe
        assert objective.views == name
