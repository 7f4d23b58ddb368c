import json
import os
import signal

import pytest
import torch

from r900ssl.engine.trainer import (
    CHECKPOINT_FORMAT,
    Trainer,
    TrainerConfig,
    TrainingDiverged,
    TrainingPreempted,
    TrainModule,
)
from r900ssl.errors import ConfigError, DataError
from tests._helpers.toy_trainer import Source, Toy, batch_at


def _cfg(**kw):
    base = {
        "max_steps": 12,
        "lr": 0.05,
        "optimizer": "adamw",
        "weight_decay": 0.05,
        "warmup_steps": 3,
        "log_every": 1,
        "ckpt_every": 4,
        "seed": 3,
        "device": "cpu",
        "progress": False,
    }
    base.update(kw)
    return TrainerConfig(**base)


def _fit(run_dir, data=None, module=None, **kw):
    torch.manual_seed(0)
    module = module or Toy()
    trainer = Trainer(module, _cfg(**kw), run_dir, data if data is not None else Source())
    return trainer, trainer.fit()


def _losses(run_dir):
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    return [(r["step"], r["loss"]) for r in rows]


class Crash(RuntimeError):
    pass


def test_resume_after_crash_continues_the_same_loss_curve(tmp_path):
    ref_trainer, _ = _fit(tmp_path / "ref")

    def crash(position):
        if position == 6:
            raise Crash("node died")

    with pytest.raises(Crash):
        _fit(tmp_path / "run", Source(hook=crash))
    assert torch.load(tmp_path / "run/checkpoints/last.pt", weights_only=True)["step"] == 4
    trainer, result = _fit(tmp_path / "run")  # same command again: resumes from step 4
    assert result["step"] == 12
    assert _losses(tmp_path / "run") == _losses(tmp_path / "ref")  # bitwise, steps 1..12, once each
    for a, b in zip(ref_trainer.module.state_dict().values(), trainer.module.state_dict().values()):
        assert torch.equal(a, b)


def test_resume_of_a_plain_iterable_fast_forwards(tmp_path):
    data = [batch_at(i) for i in range(5)]  # 5 batches a pass: positions wrap
    ref, _ = _fit(tmp_path / "ref", data, max_steps=9)
    _first, _ = _fit(tmp_path / "run", data, max_steps=4)
    resumed, _ = _fit(tmp_path / "run", data, max_steps=9)
    assert _losses(tmp_path / "run") == _losses(tmp_path / "ref")
    assert torch.equal(ref.module.net[0].weight, resumed.module.net[0].weight)


class SignalInStep(Toy):
    """Sends itself ``signum`` during the training step ``at`` (a signal while a step is in flight)."""

    def __init__(self, at: int, signum: int):
        super().__init__()
        self.at, self.signum = at, signum

    def training_step(self, batch, step):
        if step == self.at:
            os.kill(os.getpid(), self.signum)
        return super().training_step(batch, step)


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGTERM, 75), (signal.SIGINT, 130)])
def test_a_signal_during_a_step_saves_at_its_end_and_resumes_identically(tmp_path, signum, code):
    _fit(tmp_path / "ref")
    # whatever the process started with: a shell starts a background job with SIGINT ignored
    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT)}
    name = signal.Signals(signum).name
    with pytest.raises(TrainingPreempted, match=rf"stopped at step 7; rerun to resume \({name}; .*exit code {code}\)") as info:
        torch.manual_seed(0)  # the same initial weights as _fit's Toy()
        _fit(tmp_path / "run", module=SignalInStep(at=6, signum=signum))
    assert info.value.exit_code == code and info.value.step == 7
    assert torch.load(info.value.checkpoint, weights_only=True)["step"] == 7
    assert {s: signal.getsignal(s) for s in before} == before  # handlers restored
    _fit(tmp_path / "run")
    assert _losses(tmp_path / "run") == _losses(tmp_path / "ref")


def test_a_signal_while_waiting_for_data_saves_the_last_step_and_resumes_identically(tmp_path):
    _fit(tmp_path / "ref")

    def preempt(position):  # the signal arrives while the trainer waits for batch 6: no step in flight
        if position == 6:
            os.kill(os.getpid(), signal.SIGTERM)

    with pytest.raises(TrainingPreempted, match=r"stopped at step 6; rerun to resume \(SIGTERM; .*exit code 75") as info:
        _fit(tmp_path / "run", Source(hook=preempt))
    assert info.value.step == 6 and torch.load(info.value.checkpoint, weights_only=True)["step"] == 6
    _fit(tmp_path / "run")
    assert _losses(tmp_path / "run") == _losses(tmp_path / "ref")


def test_a_loader_that_blocks_for_ever_is_stopped_by_a_signal(tmp_path):
    import threading
    import time

    def blocking(position):
        while position >= 3:  # a loader stuck on a shard that never arrives; no exception reaches us
            try:
                time.sleep(0.05)
            except Exception:  # noqa: BLE001, S110 - a loader swallowing errors must not swallow the stop
                pass
        yield batch_at(position)
        yield from blocking(position + 1)

    timer = threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(TrainingPreempted, match=r"stopped at step 3; rerun to resume \(SIGINT") as info:
            _fit(tmp_path, blocking, ckpt_every=100)
    finally:
        timer.cancel()
    assert info.value.exit_code == 130
    assert torch.load(tmp_path / "checkpoints/last.pt", weights_only=True)["step"] == 3


def test_stale_temp_files_are_removed_on_start_and_skipped_samples_are_counted(tmp_path):
    (tmp_path / "checkpoints").mkdir(parents=True)
    stale = tmp_path / "checkpoints" / "last.pt.tmp-abc123"
    stale.write_bytes(b"half a checkpoint")
    keep = tmp_path / "notes.txt"
    keep.write_text("mine")

    def counted(position):
        while True:
            yield {**batch_at(position), "skipped_samples": position % 2}
            position += 1

    _, result = _fit(tmp_path, counted, max_steps=6, log_every=3)
    assert not stale.exists() and keep.read_text() == "mine"
    rows = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert [r["skipped_samples"] for r in rows] == [1, 3] and result["skipped_samples"] == 3
    assert torch.load(tmp_path / "checkpoints/last.pt", weights_only=True)["skipped_samples"] == 3
    _, result = _fit(tmp_path, counted, max_steps=8, log_every=1)  # resumed: the count goes on
    assert result["skipped_samples"] == 4


def test_nan_loss_stops_and_keeps_the_last_good_checkpoint(tmp_path):
    with pytest.raises(TrainingDiverged) as info:
        _fit(tmp_path, module=Toy(nan_at=6), log_every=5, ckpt_every=5)
    msg = str(info.value)
    assert "loss is nan at step 6" in msg and "last good checkpoint" in msg and "(step 5)" in msg
    assert "\n" not in msg
    state = torch.load(tmp_path / "checkpoints/last.pt", weights_only=True)
    assert state["step"] == 5 and all(torch.isfinite(v).all() for v in state["module"].values())


def test_checkpoint_holds_the_whole_run_state(tmp_path):
    _fit(tmp_path, max_steps=4)
    state = torch.load(tmp_path / "checkpoints/last.pt", weights_only=True)
    assert state["format"] == CHECKPOINT_FORMAT
    assert {"module", "optimizer", "step", "data_position", "rng", "config"} <= set(state)
    assert state["data_position"] == 4 and state["config"]["max_steps"] == 4
    assert set(state["rng"][0]) >= {"python", "numpy", "torch"}
    assert "ema" in state["module"]
    assert not list((tmp_path / "checkpoints").glob("*.tmp-*"))


def test_schedules_reach_the_optimizer_and_norms_get_no_decay(tmp_path):
    trainer, result = _fit(tmp_path, weight_decay=0.04, weight_decay_end=0.4, max_steps=10, warmup_steps=2)
    decayed, plain = trainer.optimizer.param_groups
    assert plain["weight_decay"] == 0.0 and all(p.ndim == 1 for p in plain["params"])
    assert all(p.ndim > 1 for p in decayed["params"])
    # the last step (9) used the cosine wd and lr of step 9
    assert decayed["weight_decay"] == pytest.approx(
        0.4 + 0.5 * (0.04 - 0.4) * (1 + torch.cos(torch.tensor(0.9 * torch.pi)).item())
    )
    rows = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert rows[0]["lr"] == pytest.approx(0.05 * 0.5) and rows[1]["lr"] == pytest.approx(0.05)
    header = (tmp_path / "metrics.csv").read_text().splitlines()[0].split(",")
    assert {"step", "loss", "pred_mean", "lr", "weight_decay", "images_per_s", "data_wait"} <= set(header)
    assert 0.0 <= rows[-1]["data_wait"] <= 1.0 and rows[-1]["images_per_s"] > 0
    assert result["step"] == 10


def test_on_after_backward_can_freeze_a_layer(tmp_path):
    torch.manual_seed(0)
    module = Toy(frozen_until=5)
    before = module.net[-1].weight.detach().clone()
    first = module.net[0].weight.detach().clone()
    Trainer(module, _cfg(max_steps=5, weight_decay=0.0), tmp_path, Source()).fit()
    assert torch.equal(module.net[-1].weight, before)
    assert not torch.equal(module.net[0].weight, first)


def test_training_loss_decreases(tmp_path):
    _fit(tmp_path, max_steps=60, log_every=10, ckpt_every=60, lr=0.02)
    losses = [loss for _, loss in _losses(tmp_path)]
    assert losses[-1] < 0.5 * losses[0]


def test_bad_configs_and_modules_fail_with_one_line():
    with pytest.raises(ConfigError, match="unknown optimizer 'adamx'; choices: adamw, adam, lars, sgd"):
        TrainerConfig(optimizer="adamx")
    with pytest.raises(ConfigError, match="unknown precision 'fp16'; choices: fp32, bf16"):
        TrainerConfig(precision="fp16")
    with pytest.raises(ConfigError, match=r"unknown trainer option\(s\) lr_max; choices: .*max_steps"):
        TrainerConfig.from_dict({"lr_max": 1.0})
    with pytest.raises(ConfigError, match="needs a TrainModule"):
        Trainer(torch.nn.Linear(2, 2), TrainerConfig(), "/tmp/x", [])


class NoLoss(TrainModule):
    def __init__(self):
        super().__init__()
        self.w = torch.nn.Parameter(torch.zeros(1))

    def training_step(self, batch, step):
        return {"value": self.w.sum()}


def test_missing_loss_and_empty_data_are_explained(tmp_path):
    with pytest.raises(ConfigError, match="must return a dict with 'loss'"):
        Trainer(NoLoss(), _cfg(), tmp_path / "a", [batch_at(0)]).fit()
    with pytest.raises(DataError, match="yields no batches"):
        Trainer(Toy(), _cfg(), tmp_path / "b", []).fit()


class Chained(Exception):
    pass


def test_a_previous_handler_runs_after_the_save(tmp_path):
    """submitit installs its own SIGUSR2 handler (it requeues the job): ours saves first, then calls it."""
    seen = {}

    def submitit_like(signum, frame):
        seen["step"] = torch.load(tmp_path / "checkpoints/last.pt", weights_only=True)["step"]
        raise Chained

    previous = signal.signal(signal.SIGUSR2, submitit_like)
    try:
        with pytest.raises(Chained):
            _fit(tmp_path, Source(hook=lambda p: p == 2 and os.kill(os.getpid(), signal.SIGUSR2)))
    finally:
        signal.signal(signal.SIGUSR2, previous)
    assert seen["step"] == 2  # the signal came while waiting for batch 2: the state after step 2 is saved


class Augment(torch.nn.Module):
    """A batch transform with its own generator, like r900ssl.data.views.BatchAugment."""

    def __init__(self):
        super().__init__()
        self.generator = torch.Generator().manual_seed(5)

    def forward(self, batch):
        noise = torch.randn(batch["x"].shape, generator=self.generator)
        return {**batch, "x": batch["x"] + 0.5 * noise}


def test_batch_transform_generators_are_part_of_the_run_state(tmp_path):
    def fit(run_dir, max_steps):
        torch.manual_seed(0)
        Trainer(Toy(), _cfg(max_steps=max_steps), run_dir, Source(), batch_transform=Augment()).fit()

    fit(tmp_path / "ref", 8)
    fit(tmp_path / "run", 4)
    fit(tmp_path / "run", 8)
    assert _losses(tmp_path / "run") == _losses(tmp_path / "ref")


def test_bf16_autocast_runs_on_cpu(tmp_path):
    _, result = _fit(tmp_path, max_steps=3, precision="bf16")
    assert result["step"] == 3 and result["loss"] == result["loss"]  # finite, not NaN
