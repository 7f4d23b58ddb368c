"""DemoDataset windows, padding, validation, normaliser and split."""

import numpy as np
import pytest
import torch

from r900ssl.errors import ConfigError, DataError
from r900ssl.policies.dataset import DemoDataset, DemoEpisode
from r900ssl.policies.normalize import FieldNormalizer, Normalizer


def _episode(name, n, offset=0.0, action_dim=5, proprio_dim=5, size=8):
    steps = np.arange(n, dtype=np.float32)[:, None]
    frames = np.zeros((n, size, size, 3), np.uint8)
    frames[:, 0, 0, 0] = np.arange(n)  # frame i is marked with the value i
    return DemoEpisode(
        path="mem",
        name=name,
        proprio=np.repeat(steps + offset, proprio_dim, 1),
        actions=np.repeat(steps + offset + 0.5, action_dim, 1),
        frames=frames,
    )


def test_bc_windows_cover_every_step_once():
    ds = DemoDataset([_episode("a", 4), _episode("b", 3)], n_obs_steps=1, horizon=1)
    assert len(ds) == 7
    item = ds[5]  # episode b, step 1
    assert item["episode"] == 1 and item["t"] == 1
    assert item["obs"]["top_rgb"].shape == (1, 8, 8, 3) and item["obs"]["top_rgb"].dtype == torch.uint8
    assert torch.equal(item["action"], torch.full((1, 5), 1.5))
    assert torch.equal(item["obs"]["proprio"], torch.full((1, 5), 1.0))


def test_diffusion_windows_pad_at_both_edges_like_sequence_sampler():
    ds = DemoDataset([_episode("a", 10)], n_obs_steps=2, horizon=16, pad_after=7)
    # starts from -pad_before=-1 to n - horizon + pad_after = 1
    assert len(ds) == 3
    first = ds[0]
    # first window: obs steps (-1, 0) -> both clamp to step 0; actions repeat the first action
    assert first["obs"]["top_rgb"][:, 0, 0, 0].tolist() == [0, 0]
    assert first["action"][:, 0].tolist()[:3] == [0.5, 0.5, 1.5]
    last = ds[len(ds) - 1]
    assert last["action"][-1, 0].item() == 9.5  # edge-padded with the last action
    assert last["t"] == 2


def test_default_pad_after_makes_every_step_a_current_observation():
    ds = DemoDataset([_episode("a", 6)], n_obs_steps=2, horizon=4)
    assert sorted(ds[i]["t"] for i in range(len(ds))) == list(range(6))


@pytest.mark.parametrize("field,kw", [("actions", {"action_dim": 4}), ("proprio", {"proprio_dim": 7})])
def test_wrong_action_or_proprio_size_is_one_line(field, kw):
    with pytest.raises(DataError, match=rf"{field} have size \d per step; expected 5") as err:
        DemoDataset([_episode("a", 3, **kw)])
    assert "\n" not in str(err.value)


def test_empty_directory_is_one_line(tmp_path):
    with pytest.raises(DataError, match="holds no \\*.hdf5"):
        DemoDataset(tmp_path)
    with pytest.raises(DataError, match="demonstration set is empty"):
        DemoDataset([])


def _write(path, episodes):
    from r900ssl.data.episodes import Episode, EpisodeWriter

    with EpisodeWriter(path) as w:
        for ep in episodes:
            attrs = {"success": ep.name != "fail", "task": "stack_two_layer", "subtask": "full", "stage": "demo",
                     "seed": 0, "green_start": (0.0, 0.0, 0.005), "red_start": (0.03, 0.0, 0.005)}
            w.write(Episode(name=ep.name, top_rgb=ep.frames, proprio=ep.proprio, actions=ep.actions, attrs=attrs))


def test_reads_episode_files_resizes_and_filters_success(tmp_path):
    _write(tmp_path / "a.hdf5", [_episode("e0", 3, size=16), _episode("fail", 2, size=16)])
    _write(tmp_path / "b.hdf5", [_episode("e1", 4, size=16)])
    ds = DemoDataset(tmp_path, image_size=8)
    assert [e.name for e in ds.episodes] == ["e0", "fail", "e1"] and len(ds) == 9
    assert ds[0]["obs"]["top_rgb"].shape == (1, 8, 8, 3)
    only = DemoDataset(tmp_path, only_success=True)
    assert [e.name for e in only.episodes] == ["e0", "e1"]
    assert only[0]["obs"]["top_rgb"].shape == (1, 16, 16, 3)


def test_normalizer_fits_training_range_to_unit_interval():
    ds = DemoDataset([_episode("a", 5), _episode("b", 5, offset=10.0)])
    norm = ds.get_normalizer("minmax")
    a = torch.from_numpy(ds.all_steps()["actions"])
    y = norm["action"].normalize(a)
    assert torch.allclose(y.min(0).values, torch.full((5,), -1.0))
    assert torch.allclose(y.max(0).values, torch.full((5,), 1.0))
    assert torch.allclose(norm["action"].unnormalize(y), a, atol=1e-5)


def test_gaussian_normalizer_and_constant_dimension():
    data = torch.tensor([[1.0, 3.0], [3.0, 3.0]])
    g = FieldNormalizer.fit(data, "gaussian")
    assert torch.allclose(g.normalize(data), torch.tensor([[-1.0, 0.0], [1.0, 0.0]]))
    m = FieldNormalizer.fit(data, "minmax")  # the constant column is centred, not divided by 0
    assert torch.isfinite(m.normalize(data)).all()


def test_a_predicted_constant_dimension_is_held_and_an_input_one_centred():
    data = torch.tensor([[1.0, 0.0], [3.0, 0.0]])  # column 1: yaw of a scripted demonstration set
    norm = Normalizer.fit({"action": data, "proprio": data}, "minmax")
    off_by = torch.tensor([[0.2, 0.05]])  # a head's error in normalised units
    out = norm["action"].unnormalize(norm["action"].normalize(data[:1]) + off_by)
    assert out[0, 0] == pytest.approx(1.2) and abs(float(out[0, 1])) < 1e-7  # held at the constant 0
    assert torch.allclose(norm["proprio"].normalize(torch.tensor([[2.0, 0.05]])), torch.tensor([[0.0, 0.05]]))
    with pytest.raises(ConfigError, match="unknown constant 'drop'; choices: centre, hold"):
        FieldNormalizer.fit(data, constant="drop")


def test_normalizer_state_round_trips():
    fitted = Normalizer.fit({"action": torch.randn(20, 5), "proprio": torch.randn(20, 5)}, "gaussian")
    fresh = Normalizer()
    fresh.load_state_dict(fitted.state_dict())
    x = torch.randn(3, 5)
    assert torch.allclose(fresh["proprio"].normalize(x), fitted["proprio"].normalize(x))
    assert fresh.is_fitted and not Normalizer().is_fitted


def test_split_is_by_episode_and_seeded():
    ds = DemoDataset([_episode(str(i), 3) for i in range(10)])
    train, val = ds.split(0.2, seed=1)
    assert len(train.episodes) == 8 and len(val.episodes) == 2
    assert not {e.name for e in train.episodes} & {e.name for e in val.episodes}
    again, _ = ds.split(0.2, seed=1)
    assert [e.name for e in again.episodes] == [e.name for e in train.episodes]


def test_attached_features_replace_frames():
    ds = DemoDataset([_episode("a", 4)], n_obs_steps=2, horizon=2)
    ds.attach_features([torch.arange(4, dtype=torch.float32)[:, None].repeat(1, 3)])
    item = ds[0]
    assert "top_rgb" not in item["obs"] and item["obs"]["feature"].shape == (2, 3)
    assert ds.feature_dim == 3


def test_feature_normalizer_standardises_and_floors_near_constant_dimensions():
    ds = DemoDataset([_episode("a", 50)])
    g = torch.Generator().manual_seed(0)
    feats = torch.randn(50, 3, generator=g)
    feats[:, 2] = 5.0 + 1e-5 * torch.randn(50, generator=g)  # nearly constant: must not be blown up
    ds.attach_features([feats])
    norm = ds.get_normalizer()["feature"]
    y = norm.normalize(feats)
    assert torch.allclose(y[:, :2].mean(0), torch.zeros(2), atol=1e-5)
    assert torch.allclose(y[:, :2].std(0, unbiased=False), torch.ones(2), atol=1e-4)
    assert y[:, 2].abs().max() < 1e-3  # scale limited by a tenth of the median std


def test_idle_steps_are_the_steps_after_which_nothing_moved():
    from r900ssl.policies.dataset import idle_steps

    proprio = np.zeros((6, 5), np.float32)
    proprio[1:, 0] = 0.01          # step 0 moves x by 1 cm
    proprio[3:, 4] = 0.5           # step 2 keeps the hand still but the fingers move
    proprio[5, 2] = 0.0001         # step 4: 0.1 mm, below the tolerance: a pause
    assert idle_steps(proprio).tolist() == [False, True, False, True, True, False]  # the last step is kept


def test_skip_idle_drops_only_the_windows_whose_current_step_is_idle():
    ep = _episode("a", 6)
    ep.proprio[:] = 0.0
    ep.proprio[1:, 0] = 0.01
    ds_all = DemoDataset([ep], n_obs_steps=1, horizon=1)
    ds = DemoDataset([ep], n_obs_steps=1, horizon=1, skip_idle=True)
    assert len(ds_all) == 6 and [ds[i]["t"] for i in range(len(ds))] == [0, 5]
    assert [s["t"] for s in (ds.subset([0])[i] for i in range(2))] == [0, 5]  # subsets keep the rule


def test_until_success_drops_the_windows_after_the_step_that_completed_the_task():
    done = _episode("done", 8)
    done.attrs["success_step"] = 4
    unlabelled = _episode("other", 3)  # no success_step (real data, older files): kept whole
    ds = DemoDataset([done, unlabelled], n_obs_steps=1, horizon=1, until_success=True)
    assert [(s["episode"], s["t"]) for s in (ds[i] for i in range(len(ds)))] == [
        (0, 0), (0, 1), (0, 2), (0, 3), (0, 4), (1, 0), (1, 1), (1, 2)]
    assert len(DemoDataset([done, unlabelled], n_obs_steps=1, horizon=1)) == 11  # off by default
    assert len(ds.subset([0])) == 5  # subsets keep the rule
