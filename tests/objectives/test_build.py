"""The registry, option checking, and the configs: every config default is the code's default, commented."""

from pathlib import Path

import pytest
import yaml
from hydra import compose, initialize_config_dir

from r900ssl.cli import CONFIG_DIR
from r900ssl.data.views import VIEWS
from r900ssl.errors import ConfigError
from r900ssl.objectives import OBJECTIVES, build_objective, load_all
from r900ssl.options import field_docs
from tests._helpers.objtools import tiny_encoder

NAMES = load_all().names()  # every objective in the package; each has its config file
CONFIGS = Path(CONFIG_DIR) / "objective"


def test_registry_holds_the_papers_objectives_and_each_has_a_config():
    assert {"dino", "mae", "moco_v3"} <= set(NAMES)
    assert sorted(p.stem for p in CONFIGS.glob("*.yaml")) == NAMES
    with pytest.raises(ConfigError, match="unknown objective 'simclr'; choices: " + ", ".join(NAMES)):
        build_objective("simclr", tiny_encoder("vit_tiny"))


def test_unknown_option_fails_with_the_options():
    with pytest.raises(ConfigError, match="unknown moco_v3 option 'tau'; choices: fixed_pos_embed, freeze_patch_embed, "):
        build_objective("moco_v3", tiny_encoder("vit_tiny"), tau=0.2)
    with pytest.raises(ConfigError, match="needs an r900ssl.encoders.Encoder, got Linear"):
        import torch

        build_objective("moco_v3", torch.nn.Linear(2, 2))


@pytest.mark.parametrize("name", NAMES)
def test_config_is_the_code_default_and_every_key_is_commented_and_documented(name):
    text = (CONFIGS / f"{name}.yaml").read_text()
    cfg = yaml.safe_load(text)
    assert cfg.pop("name") == name and cfg.pop("defaults") == [f"{name}_schema", "_self_"]
    config_class = OBJECTIVES.get(name).config_class
    assert cfg == config_class().to_dict()  # the YAML's values are the typed config's defaults
    docs = field_docs(config_class)
    assert all(len(docs.get(k, "")) > 10 for k in cfg), {k: docs.get(k) for k in cfg}
    for line in text.splitlines():
        if line and not line.startswith(("#", "defaults:", "  - ")):
            assert "#" in line, f"{name}.yaml: uncommented key: {line}"
    assert OBJECTIVES.get(name).views in VIEWS  # a view recipe of r900ssl.data.views (may be another's)


def test_a_misspelt_objective_key_fails_when_the_config_is_composed():
    from hydra.errors import ConfigCompositionException

    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base=None), pytest.raises(ConfigCompositionException) as err:
        compose("pretrain", ["objective=moco_v3", "trainer=cpu_smoke", "run_dir=unused", "objective.temprature=0.1"])
    assert "Key 'temprature' not in 'MoCoV3ConfigSchema'" in str(err.value) + str(err.value.__cause__)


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
