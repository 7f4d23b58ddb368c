"""The one training path: train_policy (Paradigm II) and the collection stages (Paradigm I) both prepare
and fit a head through r900ssl.policies.fitting, and a head declares horizon / cached features itself."""

import inspect
import re
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir

import r900ssl
from r900ssl.cli import CONFIG_DIR
from r900ssl.policies import build_policy, load_all
from r900ssl.policies.base import Policy, load_policy

N_STEPS, PAUSE = 12, range(4, 7)  # steps 3, 4 and 5 are idle: the proprio does not change over them


def _demos(path, n_episodes=3, size=32, bottom=False):
    from r900ssl.data.episodes import Episode, EpisodeWriter

    g = np.random.default_rng(0)
    with EpisodeWriter(path) as w:
        for e in range(n_episodes):
            proprio = g.random((N_STEPS, 5), dtype=np.float32)
            proprio[PAUSE] = proprio[PAUSE.start - 1]
            bottom_rgb = np.full((N_STEPS, size, size, 3), 255, np.uint8) if bottom else None
            w.write(Episode(name=f"ep{e}", top_rgb=g.integers(0, 256, (N_STEPS, size, size, 3), dtype=np.uint8),
                            bottom_rgb=bottom_rgb,
                            proprio=proprio, actions=g.random((N_STEPS, 5), dtype=np.float32),
                            attrs={"success": True, "task": "stack_extended", "subtask": "full", "stage": "demo",
                                   "seed": e, "green_start": [0.0, 0.0, 0.005], "red_start": [0.03, 0.0, 0.005]}))  # fmt: skip
    return path


@pytest.fixture
def spy(monkeypatch):
    """Records every call of the one path's two functions (and runs them)."""
    from r900ssl.policies import fitting

    calls = []
    prepare, fit = fitting.prepare_training_data, fitting.fit_policy

    def recording_prepare(policy, episodes, options=None):
        out = prepare(policy, episodes, options)
        calls.append(("prepare", policy, options, out))
        return out

    def recording_fit(policy, train_set, *args, **kwargs):
        calls.append(("fit", policy, train_set))
        return fit(policy, train_set, *args, **kwargs)

    monkeypatch.setattr(fitting, "prepare_training_data", recording_prepare)
    monkeypatch.setattr(fitting, "fit_policy", recording_fit)
    return calls


def test_train_policy_and_stage_training_take_the_one_path(tmp_path, spy):
    from r900ssl.collect.training import train_stage_policy
    from r900ssl.policies.train import train

    demos = _demos(tmp_path / "demos.hdf5")
    with initialize_config_dir(CONFIG_DIR, version_base=None):
        cfg = compose("train_policy", overrides=[
            "policy=bc_gmm_tiny", f"data.episodes={demos}", f"run_dir={tmp_path / 'run'}", "device=cpu",
            "data.val_fraction=0", f"features.cache_dir={tmp_path / 'cache'}", "trainer.max_steps=2",
            "trainer.batch_size=8", "trainer.progress=false", "policy.hidden_dims=[16,16]",
        ])  # fmt: skip
    train(cfg)
    stage_cfg = {"name": "bc_gmm", "kwargs": {"encoder": {"name": "resnet_tiny", "freeze": True}, "hidden_dims": [16, 16]},
                 "trainer": {"max_steps": 2, "batch_size": 8, "progress": False, "device": "cpu"}}  # fmt: skip
    train_stage_policy([str(demos)], tmp_path / "stage_policy.pt", tmp_path / "stage_train", stage_cfg)

    assert [c[0] for c in spy] == ["prepare", "fit", "prepare", "fit"]
    (_, p2, opt2, (train2, _, info2)), (_, p2_fit, fit_set2) = spy[0], spy[1]
    (_, p1, opt1, (train1, _, info1)), (_, p1_fit, fit_set1) = spy[2], spy[3]
    assert p2_fit is p2 and fit_set2 is train2 and p1_fit is p1 and fit_set1 is train1
    # The same head on the same episodes gets the same windows in both paradigms: its own horizon, idle
    # steps skipped by the same automatic rule (one-step head), frozen features cached.
    assert opt1.skip_idle is None and opt2.skip_idle is None
    assert opt2.feature_cache_dir == str(tmp_path / "cache") and opt1.feature_cache_dir is None
    for info, ds, policy in ((info1, train1, p1), (info2, train2, p2)):
        assert info["skip_idle_steps"] is True and info["cached_features"] is True
        assert ds.horizon == policy.horizon == 1 and ds.feature_dim == policy.feature_dim
        assert len(ds) == 3 * (N_STEPS - len(PAUSE))
    assert info2["cache_hit"] is False and info1["cache_hit"] is None
    assert np.array_equal(train1._index, train2._index)
    # ... and the normaliser each saved policy carries is fitted on the same training episodes.
    saved1, saved2 = load_policy(tmp_path / "stage_policy.pt"), load_policy(tmp_path / "run" / "policy.pt")
    for field in ("action", "proprio"):
        assert torch.equal(saved1.normalizer[field].scale, saved2.normalizer[field].scale)
        assert torch.equal(saved1.normalizer[field].offset, saved2.normalizer[field].offset)


def test_stage_training_reads_the_chosen_camera(tmp_path, spy):
    from r900ssl.collect.training import train_stage_policy

    demos = _demos(tmp_path / "demos.hdf5", bottom=True)  # bottom frames all white, top ones random
    stage_cfg = {"name": "bc_gmm", "camera": "bottom",
                 "kwargs": {"encoder": {"name": "resnet_tiny", "freeze": True}, "hidden_dims": [16, 16]},
                 "trainer": {"max_steps": 2, "batch_size": 8, "progress": False, "device": "cpu"}}  # fmt: skip
    train_stage_policy([str(demos)], tmp_path / "p.pt", tmp_path / "t", stage_cfg)
    (_, _, options, (train_set, _, _)) = spy[0]
    assert options.camera == "bottom" and train_set.camera == "bottom"
    # identical (white) frames: every cached feature is the same vector
    feats = train_set._features[0]
    assert torch.allclose(feats, feats[:1].expand_as(feats), atol=1e-5)
    assert load_policy(tmp_path / "p.pt").checkpoint_meta["camera"] == "bottom"


def test_stage_training_refuses_unknown_options(tmp_path):
    from r900ssl.collect.training import train_stage_policy
    from r900ssl.errors import ConfigError

    with pytest.raises(ConfigError, match="unknown policy option 'skip_idle'; choices: camera, kwargs, name, trainer, val_fraction"):
        train_stage_policy([], tmp_path / "p.pt", tmp_path / "t", {"skip_idle": True})


class _Chunked(Policy):
    name = "chunked_test"
    n_obs_steps = 2
    n_action_steps = 3


def test_heads_declare_their_horizon_and_whether_features_may_be_cached():
    assert _Chunked({}).horizon == 4 and _Chunked({}).supports_cached_features is False
    frozen = build_policy("bc_gmm", encoder={"name": "resnet_tiny", "freeze": True}, hidden_dims=[8])
    e2e = build_policy("bc_gmm", encoder={"name": "resnet_tiny", "freeze": False}, hidden_dims=[8])
    assert (frozen.horizon, frozen.supports_cached_features) == (1, True)
    assert (e2e.horizon, e2e.supports_cached_features) == (1, False)
    diffusion = build_policy("diffusion", encoder={"name": "resnet_tiny"}, image_size=32, horizon=8, pool="avg",
                             n_obs_steps=2, n_action_steps=4, down_dims=[16, 32], step_embed_dim=16)
    assert (diffusion.horizon, diffusion.supports_cached_features) == (8, False)
    # Every registered head has both as properties of its class (the Policy interface), never as an
    # attribute that a caller would have to probe for.
    for name in load_all().names():
        cls = load_all().get(name)
        for attr in ("horizon", "supports_cached_features"):
            assert isinstance(inspect.getattr_static(cls, attr), property), (name, attr)


def test_no_caller_probes_a_policy_for_interface_attributes():
    root = Path(r900ssl.__file__).resolve().parent.parent
    probe = re.compile(r"getattr\([^)]*[\"'](horizon|supports_cached_features|n_obs_steps|n_action_steps)[\"']")
    here = Path(__file__).resolve()
    files = [f for d in ("r900ssl", "tests", "bench", "docs") for f in (root / d).rglob("*.py") if f != here]
    found = [f"{f.relative_to(root)}:{i}" for f in files
             for i, line in enumerate(f.read_text().splitlines(), 1) if probe.search(line)]  # fmt: skip
    assert found == []
