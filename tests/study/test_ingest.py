"""The study's ``frames`` step on user data: an image folder goes through ``python -m r900ssl.shard``."""

import json

import cv2
import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from r900ssl.cli import CONFIG_DIR
from r900ssl.errors import DataError
from r900ssl.study.plan import build_plan


def _cfg(*overrides):
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
        return compose(config_name="study", overrides=["+study=micro", "device=cpu", *overrides])


def test_user_image_folder_is_sharded_then_adopted_unchanged_and_redone_when_it_changes(tmp_path):
    images = tmp_path / "my_robot_video"
    images.mkdir()
    rng = np.random.default_rng(0)
    for i in range(6):
        cv2.imwrite(str(images / f"{i:03d}.png"), rng.integers(0, 255, (40, 60, 3), dtype=np.uint8))
    run = tmp_path / "run"
    graph = build_plan(
        _cfg(f"run_dir={run}", f"frames.source={images}", "frames.resize=32"), echo=False
    ).graph
    rec = graph.run(targets=["frames"])["frames"]
    assert rec["result"]["num_frames"] == 6
    index = json.loads((run / "steps" / "frames" / "shards" / "index.json").read_text())
    assert index["total_frames"] == 6
    assert graph.status()["frames"] == "done"

    # The shards the study wrote are themselves a valid source: adopted in place, not copied.
    shard_dir = run / "steps" / "frames" / "shards"
    run2 = tmp_path / "run2"
    rec2 = build_plan(_cfg(f"run_dir={run2}", f"frames.source={shard_dir}"), echo=False).graph.run(
        targets=["frames"]
    )
    assert rec2["frames"]["result"]["shard_dir"] == str(shard_dir.resolve())
    assert not list((run2 / "steps" / "frames" / "shards").glob("*.tar"))

    # A new file in the user's folder changes the step's fingerprint: the frames are redone.
    cv2.imwrite(str(images / "006.png"), rng.integers(0, 255, (40, 60, 3), dtype=np.uint8))
    graph = build_plan(
        _cfg(f"run_dir={run}", f"frames.source={images}", "frames.resize=32"), echo=False
    ).graph
    assert graph.status()["frames"] == "stale"
    assert graph.run(targets=["frames"])["frames"]["result"]["num_frames"] == 7


def test_missing_user_source_is_one_line(tmp_path):
    with pytest.raises(
        DataError, match=r"frames.source '.*/nope' does not exist; expected a folder of videos"
    ):
        build_plan(_cfg(f"run_dir={tmp_path}", f"frames.source={tmp_path / 'nope'}"), echo=False)


def test_imagenet_weights_are_imported_from_a_local_file_with_their_architecture(tmp_path):
    import torch

    from r900ssl.encoders import build_encoder, read_metadata

    weights = tmp_path / "imagenet_vit_tiny.pth"
    source = build_encoder("vit_tiny", num_heads=6)
    torch.save(source.backbone.state_dict(), weights)  # a plain timm state_dict, as released weights are
    cfg = _cfg(
        f"run_dir={tmp_path / 'run'}",
        f"imagenet_weights.moco_v3={weights}",
        "+encoders.moco_imagenet={objective: moco_v3, arch: vit_tiny, data: imagenet, kwargs: {num_heads: 6}}",
    )
    graph = build_plan(cfg, echo=False).graph
    rec = graph.run(targets=["import_moco_imagenet"])["import_moco_imagenet"]
    export = tmp_path / "run" / "steps" / "import_moco_imagenet" / rec["result"]["encoder"]
    meta = read_metadata(export)
    assert meta["encoder_kwargs"]["num_heads"] == 6 and meta["meta"]["data"] == "imagenet"
    loaded = torch.load(export, weights_only=True)
    assert all(torch.equal(loaded[k], v) for k, v in source.backbone.state_dict().items())
