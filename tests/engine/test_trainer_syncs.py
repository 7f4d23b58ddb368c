"""Between log steps the training loop reads nothing back from the device and runs no collective."""

import torch
from torch.utils._python_dispatch import TorchDispatchMode

from r900ssl.engine import dist as dist_module
from r900ssl.engine.trainer import Trainer, TrainerConfig
from tests._helpers.toy_trainer import Source, Toy

READS = ("_local_scalar_dense", "item", "nonzero")


class Reads(TorchDispatchMode):
    """Records every op that copies a value from a tensor to the host."""

    def __init__(self, events):
        super().__init__()
        self.events = events

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        if func.overloadpacket.__name__ in READS:
            self.events.append("read")
        return func(*args, **(kwargs or {}))


class MarkSteps(torch.nn.Module):
    """A batch transform that marks where each step starts in the event list."""

    def __init__(self, events):
        super().__init__()
        self.events = events

    def forward(self, batch):
        self.events.append("step")
        return batch


def test_non_log_steps_have_no_device_read_and_no_collective(tmp_path, monkeypatch):
    events: list[str] = []
    setup = Trainer._setup

    def setup_as_rank_of_two(self):
        # After the real single-process setup, the loop sees two ranks; the collectives are recorded.
        setup(self)
        monkeypatch.setattr(dist_module, "world_size", lambda: 2)
        monkeypatch.setattr(torch.distributed, "all_reduce", lambda t, *a, **k: events.append("collective"))

        def all_gather_object(out, obj, *a, **k):
            events.append("collective")
            out[:] = [obj] * len(out)

        monkeypatch.setattr(torch.distributed, "all_gather_object", all_gather_object)

    monkeypatch.setattr(Trainer, "_setup", setup_as_rank_of_two)
    cfg = TrainerConfig(
        max_steps=8, lr=0.05, optimizer="sgd", log_every=4, ckpt_every=8, device="cpu", progress=False
    )
    trainer = Trainer(Toy(), cfg, tmp_path, Source(), batch_transform=MarkSteps(events))
    with Reads(events):
        result = trainer.fit()
    assert result["step"] == 8
    text = " ".join(events)
    # segment i: the training of step i + 1, then the end-of-step work with trainer.step == i + 1
    segments = [seg.split() for seg in text.split("step")[1:]]
    assert len(segments) == 8
    for i, seg in enumerate(segments):
        if (i + 1) % cfg.log_every:
            assert seg == [], f"step {i + 1} (not a log step) did {seg}"
        else:  # the stop flag and the finite check are collectives; the metrics one read
            assert seg.count("collective") >= 2 and "read" in seg, f"log step {i + 1} did {seg}"
