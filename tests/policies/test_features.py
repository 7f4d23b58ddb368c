"""Feature cache: hit on the same encoder + data, miss when the checkpoint or the data change."""

import numpy as np
import torch

from r900ssl.data.episodes import Episode, EpisodeWriter
from r900ssl.encoders import build_encoder, save_encoder
from r900ssl.policies.dataset import DemoDataset
from r900ssl.policies.features import FeatureCache
from r900ssl.policies.frozen import PolicyEncoder


def _write_demos(path, n=5, seed=0):
    rng = np.random.default_rng(seed)
    with EpisodeWriter(path) as w:
        for i in range(2):
            w.write(Episode(
                name=f"ep{i}", top_rgb=rng.integers(0, 255, (n, 32, 32, 3), dtype=np.uint8),
                proprio=rng.random((n, 5), dtype=np.float32), actions=rng.random((n, 5), dtype=np.float32),
                attrs={"success": True, "task": "stack_two_layer", "subtask": "full", "stage": "demo", "seed": i,
                       "green_start": (0.0, 0.0, 0.005), "red_start": (0.03, 0.0, 0.005)}))


def _encoder_file(path, seed):
    torch.manual_seed(seed)
    save_encoder(path, build_encoder("resnet_tiny"), meta={"objective": "test"})
    return str(path)


def test_cache_hits_then_invalidates_when_the_checkpoint_changes(tmp_path):
    _write_demos(tmp_path / "demos.hdf5")
    ds = DemoDataset(tmp_path / "demos.hdf5")
    ckpt = _encoder_file(tmp_path / "enc.pt", seed=0)
    cache = FeatureCache(tmp_path / "cache")

    enc = PolicyEncoder({"name": "resnet_tiny", "checkpoint": ckpt})
    first = cache.get(enc, ds)
    assert cache.last_hit is False and [f.shape for f in first] == [(5, 128), (5, 128)]
    direct = enc.encode_uint8(torch.from_numpy(ds.frames(1)))
    assert torch.allclose(first[1], direct, atol=1e-5)

    again = cache.get(PolicyEncoder({"name": "resnet_tiny", "checkpoint": ckpt}), ds)
    assert cache.last_hit is True and torch.equal(again[0], first[0])

    _encoder_file(tmp_path / "enc.pt", seed=1)  # same file name, new weights
    changed = cache.get(PolicyEncoder({"name": "resnet_tiny", "checkpoint": ckpt}), ds)
    assert cache.last_hit is False and not torch.allclose(changed[0], first[0])


def test_cache_invalidates_when_the_data_or_preprocessing_change(tmp_path):
    _write_demos(tmp_path / "demos.hdf5", seed=0)
    enc = PolicyEncoder({"name": "resnet_tiny"})
    cache = FeatureCache(tmp_path / "cache")
    first = cache.get(enc, DemoDataset(tmp_path / "demos.hdf5"))
    cache.get(enc, DemoDataset(tmp_path / "demos.hdf5", image_size=16))
    assert cache.last_hit is False  # another preprocessing
    _write_demos(tmp_path / "demos.hdf5", seed=1)  # rewritten file
    second = cache.get(enc, DemoDataset(tmp_path / "demos.hdf5"))
    assert cache.last_hit is False and not torch.allclose(first[0], second[0])


def test_feature_cache_policy_and_episode_files_follow_the_umask(tmp_path):
    import os

    from r900ssl.policies import build_policy

    old = os.umask(0o022)
    try:
        _write_demos(tmp_path / "demos.hdf5")
        ds = DemoDataset(tmp_path / "demos.hdf5")
        cache = FeatureCache(tmp_path / "cache")
        cache.get(PolicyEncoder({"name": "resnet_tiny"}), ds)
        policy = build_policy("bc_gmm", encoder={"name": "resnet_tiny"}, hidden_dims=[8])
        written = [tmp_path / "demos.hdf5", *(tmp_path / "cache").iterdir(), policy.save(tmp_path / "policy.pt")]
    finally:
        os.umask(old)
    assert len(written) >= 3
    for path in written:
        assert path.stat().st_mode & 0o777 == 0o644, path
