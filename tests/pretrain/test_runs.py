import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from r900ssl.encoders import load_encoder
from r900ssl.errors import ConfigError
from r900ssl.pretrain import run

SMOKE = ("trainer=cpu_smoke", "frames.synthetic_frames=32", "trainer.log_every=1")


def _losses(run_dir):
    return [
        (r["step"], r["loss"])
        for r in map(json.loads, (Path(run_dir) / "metrics.jsonl").read_text().splitlines())
    ]


@pytest.mark.slow
@pytest.mark.parametrize("cell", ["moco_vits", "dino_vits", "mae_vits", "moco_r18", "dino_r18"])
def test_smoke_run_per_objective_and_encoder_family_exports_the_trained_backbone(
    compose_pretrain, tmp_path, cell
):
    result = run(
        compose_pretrain(f"+experiment={cell}", *SMOKE, "trainer.max_steps=2", f"run_dir={tmp_path}")
    )
    assert result["step"] == 2 and np.isfinite(result["loss"])
    meta = json.loads((tmp_path / "encoder.pt.json").read_text())
    assert (
        meta["meta"]["steps"] == 2
        and meta["meta"]["experiment"] == cell
        and len(meta["meta"]["config_hash"]) == 16
        and "collapse" not in meta["meta"]  # none of these runs ends collapsed
    )
    # the objective's typed options, as plain values: every option, the smoke sizes among them
    from r900ssl.objectives import OBJECTIVES

    options = meta["meta"]["objective_config"]
    name = meta["meta"]["objective"]
    assert OBJECTIVES.get(name).config_class.from_dict(options).to_dict() == options
    assert options.get("hidden_dim", options.get("decoder_dim")) in (32, 64)
    exported = load_encoder(tmp_path / "encoder.pt")
    # The export is the backbone the objective releases (MoCo: base encoder, DINO: teacher), as stored
    # in the run checkpoint under that prefix; load_encoder finds the same one in last.pt.
    from_run = load_encoder(tmp_path / "checkpoints/last.pt", exported.name, **exported.build_kwargs)
    for key, value in exported.backbone.state_dict().items():
        assert torch.equal(value, from_run.backbone.state_dict()[key]), key
    rows = (tmp_path / "metrics.csv").read_text().splitlines()
    assert (
        rows[0].startswith("step,loss")
        and "images_per_s" in rows[0]
        and "data_wait" in rows[0]
        and len(rows) == 3
    )
    assert (tmp_path / "config.yaml").exists()


def test_mae_on_a_resnet_cell_stops_with_a_clear_error(compose_pretrain, tmp_path):
    with pytest.raises(ConfigError, match="objective 'mae' needs a ViT encoder"):
        run(compose_pretrain("+experiment=mae_r18", *SMOKE, f"run_dir={tmp_path}"))


@pytest.mark.slow
def test_resumed_pipeline_run_continues_the_same_loss_curve(compose_pretrain, tmp_path, monkeypatch):
    args = ("+experiment=moco_r18", *SMOKE, "trainer.max_steps=4", "trainer.ckpt_every=100")
    run(compose_pretrain(*args, f"run_dir={tmp_path / 'ref'}"))

    from r900ssl.data.synthetic import SyntheticFrames

    original = SyntheticFrames.batch

    def preempt_at_batch_2(self, position):
        if position == 2:
            os.kill(os.getpid(), signal.SIGTERM)
        return original(self, position)

    monkeypatch.setattr(SyntheticFrames, "batch", preempt_at_batch_2)
    with pytest.raises(SystemExit) as info:
        run(compose_pretrain(*args, f"run_dir={tmp_path / 'run'}"))
    assert info.value.code == 75
    monkeypatch.setattr(SyntheticFrames, "batch", original)
    run(compose_pretrain(*args, f"run_dir={tmp_path / 'run'}"))
    assert _losses(tmp_path / "run") == _losses(tmp_path / "ref")  # views, augmentation and weights alike


@pytest.mark.slow
def test_sigterm_to_the_entry_point_saves_exits_75_and_the_rerun_resumes(compose_pretrain, tmp_path):
    cmd = [
        sys.executable,
        "-m",
        "r900ssl.pretrain",
        "+experiment=moco_r18",
        *SMOKE,
        "trainer.max_steps=100000",
        "trainer.ckpt_every=100000",
        f"run_dir={tmp_path}",
    ]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.monotonic() + 240
        log = tmp_path / "metrics.jsonl"  # created empty at start-up; its first row is logged while training
        while not (log.exists() and log.stat().st_size > 0) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        assert proc.poll() is None, proc.communicate()[1]
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 75, err
    assert "stopped at step" in err and "rerun to resume (SIGTERM" in err and "Traceback" not in err
    saved = torch.load(tmp_path / "checkpoints/last.pt", weights_only=True)["step"]
    assert saved >= 1 and _losses(tmp_path)[-1][0] == saved
    result = run(
        compose_pretrain(
            "+experiment=moco_r18", *SMOKE, f"trainer.max_steps={saved + 1}", f"run_dir={tmp_path}"
        )
    )
    assert result["step"] == saved + 1
    assert [s for s, _ in _losses(tmp_path)] == list(range(1, saved + 2))


def test_export_records_frames_seen_and_a_finished_run_rerun_changes_nothing(compose_pretrain, tmp_path):
    args = ("+experiment=moco_vits", *SMOKE, "trainer.max_steps=3", f"run_dir={tmp_path}")
    first = run(compose_pretrain(*args))
    meta_path = tmp_path / "encoder.pt.json"
    meta = json.loads(meta_path.read_text())["meta"]
    batch = int(compose_pretrain(*args).trainer.batch_size)
    assert meta["num_frames"] == 3 * batch  # frames seen, not the schedule's frame count
    assert meta["final_loss"] == first["loss"] == _losses(tmp_path)[-1][1]
    files = [tmp_path / "encoder.pt", meta_path, tmp_path / "config.yaml", tmp_path / "metrics.jsonl"]
    before = [(p.read_bytes(), p.stat().st_mtime_ns) for p in files]
    again = run(compose_pretrain(*args))
    assert again["loss"] == first["loss"] and again["step"] == 3
    assert [(p.read_bytes(), p.stat().st_mtime_ns) for p in files] == before


@pytest.mark.slow
def test_a_collapsed_dino_run_says_so_in_its_export(compose_pretrain, tmp_path, caplog):
    from types import SimpleNamespace

    from r900ssl.study.steps import _encoder_result

    # A teacher temperature of 10 sharpens nothing: the centred targets are uniform from the first step.
    flat = ("objective.teacher_temp=10", "objective.warmup_teacher_temp=10")
    result = run(compose_pretrain("+experiment=dino_vits", *SMOKE, "trainer.max_steps=2", *flat,
                                  f"run_dir={tmp_path / 'flat'}"))  # fmt: skip
    meta = json.loads((tmp_path / "flat" / "encoder.pt.json").read_text())["meta"]
    assert meta["collapse"].startswith("DINO collapsed to the uniform output") and result["collapse"] == meta["collapse"]
    assert "the exported encoder is not a trained one" in caplog.text
    # a study's pre-training step carries the line to its report
    step = SimpleNamespace(out=tmp_path / "flat")
    assert _encoder_result(step, metrics=None)["collapse"] == meta["collapse"]
