"""One typed config per head: defaults and a docstring for every field, one-line checks, the Hydra schema
of its YAML, and the dict its checkpoint stores (an old checkpoint still loads)."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException

from r900ssl.cli import CONFIG_DIR
from r900ssl.errors import ConfigError
from r900ssl.options import field_docs
from r900ssl.policies import POLICIES, load_all
from r900ssl.policies.base import load_policy
from r900ssl.policies.config import HeadConfig

FIXTURES = Path(__file__).parent / "fixtures"
HEADS = ("bc_gmm", "diffusion")


def _config_class(head):
    return load_all().get(head).config_class


@pytest.mark.parametrize("head", HEADS)
def test_every_option_has_a_default_and_a_docstring(head):
    cls = _config_class(head)
    assert issubclass(cls, HeadConfig) and cls.owner == head
    docs = field_docs(cls)
    for f in dataclasses.fields(cls):
        assert f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING, f.name
        assert len(docs.get(f.name, "")) > 10, f"{head}.{f.name} has no docstring"


@pytest.mark.parametrize("head", HEADS)
def test_the_yaml_holds_exactly_the_config_fields_and_its_defaults_are_valid(head):
    cls = _config_class(head)
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
        cfg = compose("train_policy", overrides=[f"policy={head}", "data.episodes=x", "run_dir=x"])
    keys = set(cfg.policy) - {"name", "train"}
    assert keys == {f.name for f in dataclasses.fields(cls)}
    from omegaconf import OmegaConf

    values = OmegaConf.to_container(cfg.policy, resolve=True)
    values.pop("name"), values.pop("train")
    assert cls.from_dict(values).to_dict()["action_dim"] == 5  # the YAML's values pass the checks


@pytest.mark.parametrize(("override", "words"), [
    ("policy.num_mode=3", "Key 'num_mode' not in 'BCGMMConfigSchema'"),
    ("policy.num_modes=three", "could not be converted to Integer"),
])  # fmt: skip
def test_a_misspelt_or_mistyped_policy_key_fails_when_the_config_is_composed(override, words):
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None), pytest.raises(ConfigCompositionException) as err:
        compose("train_policy", overrides=["policy=bc_gmm_tiny", "data.episodes=x", "run_dir=x", override])
    assert words in str(err.value) + str(err.value.__cause__)


def test_a_bad_option_is_one_line_before_anything_is_built():
    cls = _config_class("bc_gmm")
    with pytest.raises(ConfigError, match="unknown bc_gmm option 'num_mode'; choices: action_dim, action_frame, "):
        cls.from_dict({"num_mode": 3})
    with pytest.raises(ConfigError, match="unknown eval_sampling 'modes'; choices: sample, mode"):
        cls(eval_sampling="modes")
    with pytest.raises(ConfigError, match="unknown readout 'pool'; choices: pooled, keypoints"):
        cls(readout="pool")


def test_the_checkpoint_stores_the_config_and_rebuilds_the_head(tmp_path):
    policy = POLICIES.build("bc_gmm", encoder={"name": "resnet_tiny", "freeze": True}, hidden_dims=[8], num_modes=2)
    saved = torch.load(policy.save(tmp_path / "p.pt"), weights_only=True)["config"]
    expected = policy.cfg.to_dict()
    for key in ("n_obs_steps", "n_action_steps"):
        expected.pop(key)
    assert saved == expected and saved["hidden_dims"] == [8] and saved["encoder"]["name"] == "resnet_tiny"
    assert load_policy(tmp_path / "p.pt").cfg == policy.cfg


def test_a_checkpoint_written_before_the_typed_configs_still_loads_and_acts_the_same():
    """``fixtures/bc_gmm_untyped_config.pt`` was saved by the BC-GMM whose options were constructor keywords
    copied into a dict by hand; ``..._io.npz`` holds an observation and the action it gave then."""
    policy = load_policy(FIXTURES / "bc_gmm_untyped_config.pt", expect="bc_gmm")
    io = np.load(FIXTURES / "bc_gmm_untyped_config_io.npz")
    action = policy.predict_action({"top_rgb": io["top_rgb"], "proprio": io["proprio"]})
    np.testing.assert_allclose(action, io["action"], rtol=1e-5, atol=1e-6)
    assert policy.cfg.num_modes == 2 and policy.cfg.hidden_dims == [16]
