"""robomimic-layout HDF5 in (fixture from robomimic's documented layout) and out (export checked with
robomimic's own SequenceDataset and get_env_metadata_from_dataset when robomimic is importable)."""

import json

import h5py
import numpy as np
import pytest

from r900ssl.data.episodes import EpisodeReader
from r900ssl.data.formats import detect_format, read_episodes
from r900ssl.data.robomimic import RobomimicFile
from r900ssl.errors import DataError
from tests._helpers.datatools import make_episode_file
from tests._helpers.foreign_layouts import write_robomimic


def test_reader_orders_demos_by_number_and_reads_masks_and_keys(tmp_path):
    path = write_robomimic(tmp_path / "image.hdf5", lengths=(8, 6, 7, 5) + (3,) * 7)
    f = RobomimicFile(path)
    assert f.demos[:3] == ["demo_0", "demo_1", "demo_2"] and f.demos[-1] == "demo_10"  # not "demo_10" < "demo_2"
    assert f.image_keys() == ["agentview_image", "robot0_eye_in_hand_image"]
    assert f.split_of["demo_1"] == "valid" and f.split_of["demo_0"] == "train"
    with h5py.File(path) as h:
        want = np.concatenate([h["data/demo_2/obs/robot0_eef_pos"][()], h["data/demo_2/obs/robot0_gripper_qpos"][()]], 1)
        np.testing.assert_array_equal(f.low_dim("demo_2", ["robot0_eef_pos", "robot0_gripper_qpos"]), want.astype(np.float32))
        np.testing.assert_array_equal(f.array("demo_2", "actions"), h["data/demo_2/actions"][()].astype(np.float32))
    assert f.frames("demo_1", "agentview_image").shape == (6, 32, 32, 3)
    with pytest.raises(Exception, match="unknown robomimic key of demo_0 'agentview'"):
        f.frames("demo_0", "agentview")


def test_key_map_defaults_and_formats(tmp_path):
    path = write_robomimic(tmp_path / "image.hdf5")
    assert detect_format(path) == "robomimic"
    assert detect_format(make_episode_file(tmp_path / "eps.hdf5")) == "r900"
    eps = read_episodes(path, "auto")
    assert [e.name for e in eps] == ["demo_0", "demo_1", "demo_2", "demo_3"]
    assert eps[0].proprio.shape == (8, 3 + 4 + 2) and eps[0].actions.shape == (8, 7)
    assert eps[0].source["top"] == "agentview_image" and eps[1].attrs["split"] == "valid"
    eps = read_episodes(path, "robomimic", {"top": "robot0_eye_in_hand_image", "proprio": ["object"]})
    assert eps[0].proprio.shape == (8, 10) and eps[0].source["top"] == "robot0_eye_in_hand_image"


def test_shard_reads_a_robomimic_image_key(tmp_path):
    import tarfile

    from r900ssl.data.sharding import ShardingRun, ShardSettings

    path = write_robomimic(tmp_path / "image.hdf5")
    index = ShardingRun(str(path), str(tmp_path / "shards"), ShardSettings(camera="agentview_image", resize=None)).run()
    assert index["total_frames"] == 8 + 6 + 7 + 5
    with tarfile.open(tmp_path / "shards" / "frames-000000.tar") as tar:
        metas = [json.load(tar.extractfile(m)) for m in tar.getmembers() if m.name.endswith(".json")]
    assert [m["episode"] for m in metas[:9]] == ["demo_0"] * 8 + ["demo_1"]
    assert {m["camera"] for m in metas} == {"agentview_image"}


def test_export_has_env_args_demo_names_rewards_dones_and_masks(tmp_path):
    from r900ssl.data.export import write_robomimic as export

    src = make_episode_file(tmp_path / "eps.hdf5", lengths=(6, 4, 5))
    out = export(src, tmp_path / "rm.hdf5", val_fraction=0.34, split_seed=0)
    reader = EpisodeReader(src)
    with h5py.File(out) as f:
        assert sorted(f["data"].keys()) == ["demo_0", "demo_1", "demo_2"]
        env = json.loads(f["data"].attrs["env_args"])
        assert env["env_name"] == "r900ssl/PlanarPush-v0" and env["env_kwargs"]["image_size"] == 32
        train = sorted(x.decode() for x in f["mask/train"][()])
        valid = sorted(x.decode() for x in f["mask/valid"][()])
        assert len(valid) == 1 and sorted(train + valid) == ["demo_0", "demo_1", "demo_2"]
        for i, name in enumerate(reader.names()):
            g = f[f"data/demo_{i}"]
            ep = reader.load(name)
            assert g.attrs["r900ssl_name"] == name and g.attrs["num_samples"] == len(ep)
            np.testing.assert_array_equal(g["actions"][()], ep.actions)
            np.testing.assert_array_equal(g["obs/top_rgb"][()], ep.top_rgb)
            assert g["dones"][()].tolist() == [0] * (len(ep) - 1) + [1]
            assert g["rewards"][()].tolist() == [0.0] * (len(ep) - 1) + [float(ep.attrs["success"])]
    # The masks give the split of a DemoDataset read back from the export.
    from r900ssl.policies.dataset import DemoDataset

    ds = DemoDataset(out)  # auto: a file with masks is robomimic; top_rgb and proprio are its defaults
    tr, va = ds.split(0.1, seed=123)
    assert [e.name for e in va.episodes] == valid and [e.name for e in tr.episodes] == train
    # the episode labels come back with the demos; only_success keeps the successful ones
    labels = {e.name: e.attrs for e in ds.episodes}
    for i, name in enumerate(reader.names()):
        want = reader.load(name).attrs
        got = labels[f"demo_{i}"]
        assert (got["success"], got["stage"], got["seed"]) == (bool(want["success"]), want["stage"], want["seed"])
    kept = DemoDataset(out, only_success=True).episodes
    assert len(kept) == sum(bool(reader.load(n).attrs["success"]) for n in reader.names()) < len(ds.episodes)
    with pytest.raises(DataError, match="exists; pass overwrite=true"):
        export(src, out)


def test_robomimic_itself_opens_the_export(tmp_path):
    pytest.importorskip("robomimic", reason="robomimic is not importable (pip install --no-deps robomimic termcolor six)")
    import robomimic.utils.file_utils as FileUtils
    import robomimic.utils.obs_utils as ObsUtils
    from robomimic.utils.dataset import SequenceDataset

    from r900ssl.data.export import write_robomimic as export

    src = make_episode_file(tmp_path / "eps.hdf5", lengths=(6, 4, 5))
    out = export(src, tmp_path / "rm.hdf5", val_fraction=0.34)
    meta = FileUtils.get_env_metadata_from_dataset(str(out))
    assert meta["env_name"] == "r900ssl/PlanarPush-v0"
    ObsUtils.initialize_obs_utils_with_obs_specs({"obs": {"low_dim": ["proprio"], "rgb": ["top_rgb"]}})
    for filt in ("train", "valid"):
        ds = SequenceDataset(hdf5_path=str(out), obs_keys=("proprio", "top_rgb"),
                             dataset_keys=("actions", "rewards", "dones"), load_next_obs=False,
                             frame_stack=1, seq_length=1, pad_frame_stack=True, pad_seq_length=True,
                             get_pad_mask=False, goal_mode=None, hdf5_cache_mode=None,
                             hdf5_use_swmr=True, hdf5_normalize_obs=False, filter_by_attribute=filt)
        with h5py.File(out) as f:
            demos = [x.decode() for x in f[f"mask/{filt}"][()]]
            steps = sum(int(f[f"data/{d}"].attrs["num_samples"]) for d in demos)
        assert len(ds) == steps and ds.demos == sorted(demos, key=lambda d: int(d[5:]))
        item = ds[0]
        with h5py.File(out) as f:
            np.testing.assert_array_equal(item["actions"][0], f[f"data/{ds.demos[0]}/actions"][0])
        assert item["obs"]["proprio"].shape == (1, 5) and item["dones"].shape == (1,)


def test_demo_dataset_takes_the_widths_from_the_data_and_rejects_mixed_widths(tmp_path):
    from r900ssl.policies.dataset import DemoDataset

    a = write_robomimic(tmp_path / "a.hdf5", action_dim=7)
    ds = DemoDataset(a, keys={"proprio": ["robot0_eef_pos"]})
    assert (ds.action_dim, ds.proprio_dim) == (7, 3) and ds[0]["action"].shape == (1, 7)
    assert ds[0]["obs"]["top_rgb"].shape == (1, 32, 32, 3)
    b = write_robomimic(tmp_path / "b.hdf5", action_dim=6)
    with pytest.raises(DataError, match="actions have size 6 per step; expected 7"):
        DemoDataset([a, b])


ROBOMIMIC_BC = """
import sys
from robomimic.config import config_factory
import robomimic.scripts.train as train_script

out, data = sys.argv[1], sys.argv[2]
config = config_factory("bc")  # robomimic's default BC config: hdf5_load_next_obs=True among them
with config.values_unlocked():
    config.train.data, config.train.output_dir, config.experiment.name = data, out, "r900ssl_export"
    config.experiment.rollout.enabled = False  # no robosuite environment here
    config.experiment.logging.log_tb = False
    config.experiment.logging.terminal_output_to_txt = False
    config.experiment.save.enabled = False
    config.experiment.epoch_every_n_steps = 3  # one short epoch
    config.experiment.validation_epoch_every_n_steps = 2
    config.train.num_epochs, config.train.batch_size, config.train.cuda = 1, 4, False
    config.observation.modalities.obs.low_dim = ["proprio"]  # our keys
    config.observation.modalities.obs.rgb = ["top_rgb"]
    config.observation.encoder.rgb.obs_randomizer_class = None  # its 76-px crop is larger than these frames
train_script.train(config, device="cpu")
print("r900ssl: robomimic trained")
"""


@pytest.mark.slow
def test_robomimics_own_bc_training_runs_an_epoch_on_the_export(tmp_path):
    """robomimic 0.3.0's ``scripts/train.py`` ``train`` with its default BC config (rollouts off, our obs
    keys): it reads ``next_obs`` by default, so the export writes them as robomimic's datasets do."""
    pytest.importorskip("robomimic", reason="robomimic is not importable (make setup installs it)")
    pytest.importorskip("imageio", reason="robomimic's train utilities import imageio (make setup installs it)")
    import subprocess
    import sys

    from r900ssl.data.export import write_robomimic as export

    src = make_episode_file(tmp_path / "eps.hdf5", lengths=(6, 4, 5))
    out = export(src, tmp_path / "rm.hdf5", val_fraction=0.34)
    with h5py.File(out) as f:
        obs, nxt = f["data/demo_0/obs"], f["data/demo_0/next_obs"]
        assert sorted(nxt) == sorted(obs)
        for key in obs:
            np.testing.assert_array_equal(nxt[key][:-1], obs[key][1:])
            np.testing.assert_array_equal(nxt[key][-1], obs[key][-1])
    proc = subprocess.run([sys.executable, "-c", ROBOMIMIC_BC, str(tmp_path / "train"), str(out)],
                          capture_output=True, text=True, timeout=600, check=False, cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-3000:]
    assert "Train Epoch 1" in proc.stdout and "r900ssl: robomimic trained" in proc.stdout
