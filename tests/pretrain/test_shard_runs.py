"""Pre-training on frame shards: unreadable shards end with one line, a resumed run equals the
uninterrupted one batch for batch."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from r900ssl import pretrain
from r900ssl.data.shards import ShardWriter


def _losses(run_dir):
    return [
        (r["step"], r["loss"])
        for r in map(json.loads, (Path(run_dir) / "metrics.jsonl").read_text().splitlines())
    ]


@pytest.fixture(scope="module")
def six_shards(tmp_path_factory):
    """600 frames of 64 px in 6 shards: a coloured square at a random place on a noisy plate."""
    out = tmp_path_factory.mktemp("frames") / "shards"
    rng = np.random.default_rng(0)
    with ShardWriter(out, frames_per_shard=100) as w:
        for i in range(600):
            img = rng.integers(0, 40, (64, 64, 3), dtype=np.uint8)
            y, x = rng.integers(0, 48, 2)
            img[y : y + 16, x : x + 16] = rng.integers(80, 256, 3, dtype=np.uint8)
            w.add(img, {"source": "synthetic", "frame": i})
    return out


@pytest.mark.parametrize("workers", [0, 1])
def test_all_shards_unreadable_ends_with_one_line_and_exit_2(tmp_path, workers):
    shards = tmp_path / "d"
    shards.mkdir()
    (shards / "frames-000000.tar").write_bytes(np.random.default_rng(0).bytes(100_000))
    (shards / "frames-000001.tar").write_bytes(b"")
    cmd = [
        sys.executable,
        "-m",
        "r900ssl.pretrain",
        "+experiment=moco_vits",
        "trainer=cpu_smoke",
        f"frames.shards={shards}",
        f"trainer.num_workers={workers}",
        f"run_dir={tmp_path / 'run'}",
        f"export={tmp_path / 'encoder.pt'}",
    ]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    # the timeout only guards against the hang this test is about; it is not a speed assertion
    proc = subprocess.run(cmd, check=False, capture_output=True, text=True, env=env, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.splitlines() == [
        "error: 0 samples from 2 shards: frames-000000.tar: not a tar file; frames-000001.tar: empty"
    ]
    assert len(proc.stdout.splitlines()) < 10  # a warning per shard, not one per draw
    assert not (tmp_path / "encoder.pt").exists()


@pytest.mark.timeout(900)  # three short runs; a minute or more on a loaded 2-core machine
@pytest.mark.parametrize("workers", [0, 2])
def test_resumed_run_on_shards_equals_the_uninterrupted_one(
    compose_pretrain, six_shards, tmp_path, monkeypatch, workers
):
    args = (
        "+experiment=moco_vits",
        "trainer=cpu_smoke",
        f"frames.shards={six_shards}",
        "frames.shuffle=50",
        "trainer.max_steps=24",
        "trainer.log_every=1",
        "trainer.ckpt_every=100",
        f"trainer.num_workers={workers}",
    )
    pretrain.run(compose_pretrain(*args, f"run_dir={tmp_path / 'ref'}", f"export={tmp_path / 'ref.pt'}"))
    reference = _losses(tmp_path / "ref")
    assert [s for s, _ in reference] == list(range(1, 25))

    original = pretrain.build_data

    def preempted_at_step_10(cfg, cpu_transform, batch_size):
        data, desc = original(cfg, cpu_transform, batch_size)

        def factory(position):
            for i, batch in enumerate(data(position), start=position):
                if i == 9:  # SIGTERM while waiting for batch 10: the trainer saves after step 9, exits 75
                    os.kill(os.getpid(), signal.SIGTERM)
                yield batch

        return factory, desc

    run = (f"run_dir={tmp_path / 'run'}", f"export={tmp_path / 'run.pt'}")
    monkeypatch.setattr(pretrain, "build_data", preempted_at_step_10)
    with pytest.raises(SystemExit) as info:
        pretrain.run(compose_pretrain(*args, *run))
    assert info.value.code == 75
    assert [s for s, _ in _losses(tmp_path / "run")] == list(range(1, 10))
    monkeypatch.setattr(pretrain, "build_data", original)
    pretrain.run(compose_pretrain(*args, *run))
    assert _losses(tmp_path / "run") == reference


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_resumed_two_rank_gloo_run_on_shards_equals_the_uninterrupted_one(six_shards, tmp_path):
    import torch.multiprocessing as mp

    from tests._helpers.pretrain_ddp import run_rank

    def launch(run_dir, preempt_at=None):
        overrides = [
            "+experiment=moco_vits",
            "trainer=cpu_smoke",
            f"frames.shards={six_shards}",
            "frames.shuffle=50",
            "trainer.max_steps=16",
            "trainer.log_every=1",
            "trainer.ckpt_every=100",
            "device=cpu",
            f"run_dir={run_dir}",
            f"export={run_dir}.pt",
        ]
        args = (2, _free_port(), overrides, preempt_at, str(tmp_path))
        mp.spawn(run_rank, args=args, nprocs=2, join=True)
        return [json.loads((tmp_path / f"exit{r}.json").read_text()) for r in range(2)]

    assert launch(tmp_path / "ref") == [0, 0]
    reference = _losses(tmp_path / "ref")
    assert [s for s, _ in reference] == list(range(1, 17))
    assert launch(tmp_path / "run", preempt_at=6) == [75, 75]
    assert [s for s, _ in _losses(tmp_path / "run")] == list(range(1, 7))
    assert launch(tmp_path / "run") == [0, 0]
    assert _losses(tmp_path / "run") == reference
