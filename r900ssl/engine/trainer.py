"""The one training loop of r900ssl: every SSL objective and every policy head trains through ``Trainer``.

A model is a :class:`TrainModule` that turns a batch into a dict of scalars (``"loss"`` required) and may
hook into the step (``on_after_backward``: e.g. DINO zeroes its last layer's gradients in the first
epoch; ``on_step_end``: MoCo v3's momentum encoder, DINO's teacher, EMA weights). The trainer owns
everything else: device and DDP, optimiser (AdamW/Adam/SGD/LARS), per-iteration warm-up + cosine learning
rate and (DINO) cosine weight decay, bf16 autocast, ``torch.compile``, gradient clipping, NaN/inf
detection, atomic checkpoints of the whole run state with automatic resume, SLURM preemption, logging.

>>> import torch
>>> from torch import nn
>>> class Regress(TrainModule):
...     def __init__(self):
...         super().__init__()
...         self.w = nn.Linear(3, 1)
...     def training_step(self, batch, step):
...         return {"loss": ((self.w(batch["x"]) - batch["y"]) ** 2).mean()}
>>> data = [{"x": torch.randn(8, 3), "y": torch.randn(8, 1)} for _ in range(4)]
>>> import tempfile
>>> cfg = TrainerConfig(max_steps=6, lr=0.01, log_every=2, ckpt_every=3, progress=False)
>>> Trainer(Regress(), cfg, tempfile.mkdtemp(), data).fit()["step"]
6
"""

from __future__ import annotations

import contextlib
import dataclasses
import inspect
import logging
import os
import random
import signal
import time
import typing
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from r900ssl.engine import dist
from r900ssl.engine.logging import RunLogger
from r900ssl.engine.optim import OPTIMIZERS, build_optimizer
from r900ssl.engine.schedules import SCHEDULES, cosine_value, lr_at
from r900ssl.errors import ConfigError, DataError, R900Error
from r900ssl.io import TMP_MARK, atomic_torch_save, safe_torch_load

log = logging.getLogger("r900ssl.trainer")

CHECKPOINT_FORMAT = "r900ssl-run/1"
#: Exit status after a preemption signal was handled (checkpoint saved): EX_TEMPFAIL, "try again".
PREEMPTED_EXIT_CODE = 75
#: Exit status after Ctrl-C (SIGINT) was handled and the run state saved: 128 + SIGINT, as a shell reports it.
INTERRUPTED_EXIT_CODE = 130
PREEMPT_SIGNALS = ("SIGTERM", "SIGINT", "SIGUSR1", "SIGUSR2")
#: With several processes, a rank that got a stop signal while waiting for data stops on its own only if the
#: wait lasts this long (seconds): a batch that comes sooner is trained and all ranks stop together after it.
STUCK_WAIT_S = 60.0
PRECISIONS = ("fp32", "bf16")
DEVICES = ("auto", "cpu", "cuda")


class TrainingDiverged(R900Error):
    """The loss became NaN or infinite; the last good checkpoint is left in place."""


class TrainingPreempted(Exception):
    """A stop signal arrived; the run state was saved and the process should exit (and may be requeued).

    ``exit_code`` is 75 (EX_TEMPFAIL) after SIGTERM/SIGUSR1/SIGUSR2, 130 after SIGINT (Ctrl-C).
    """

    exit_code = PREEMPTED_EXIT_CODE

    def __init__(self, message: str, step: int, checkpoint: Path, exit_code: int = PREEMPTED_EXIT_CODE):
        super().__init__(message)
        self.step = step
        self.checkpoint = checkpoint
        self.exit_code = exit_code


class _StopWhileWaiting(BaseException):
    """Raised by the signal handler when a stop signal arrives while no step is in progress (the trainer
    waits for data). A BaseException, so that a loader's ``except Exception`` cannot swallow it."""


class TrainModule(nn.Module):
    """Base class of everything the :class:`Trainer` trains (objectives, policy heads)."""

    def training_step(self, batch: Any, step: int) -> dict[str, torch.Tensor]:
        """Return a dict of scalar tensors; ``"loss"`` is minimised, the others are logged (means)."""
        raise NotImplementedError

    def param_groups(self, weight_decay: float) -> list[dict]:
        """Optimiser groups. Default: weight decay on weights, none on biases, norms and other 1-D params."""
        decay, no_decay = [], []
        for name, p in self.named_parameters():
            if not p.requires_grad:
                continue
            (no_decay if p.ndim <= 1 or name.endswith(".bias") else decay).append(p)
        return [
            {"params": decay, "weight_decay": weight_decay},
            {"params": no_decay, "weight_decay": 0.0, "lars_exclude": True},
        ]

    def on_after_backward(self, step: int) -> None:
        """Called after ``loss.backward()``, before clipping and the optimiser step."""

    def on_step_end(self, step: int, max_steps: int) -> None:
        """Called after the optimiser step (momentum encoders, EMA, teacher updates)."""


@dataclass
class TrainerConfig:
    """Optimisation and run settings (the ``trainer`` config group has the same keys and comments)."""

    max_steps: int = 1000  # optimisation steps in total (iterations, not epochs)
    batch_size: int = 64  # samples per step summed over all processes (entry points split it by rank)
    optimizer: str = "adamw"  # adamw | adam | lars | sgd
    lr: float = 1e-4  # peak learning rate after warm-up
    betas: tuple[float, float] = (0.9, 0.999)  # Adam(W) betas
    momentum: float = 0.9  # SGD / LARS momentum
    weight_decay: float = 0.0  # weight decay of the decayed group (biases/norms get none)
    weight_decay_end: float | None = None  # cosine weight-decay target (DINO 0.4); None = constant
    warmup_steps: int = 0  # linear learning-rate warm-up steps
    schedule: str = "cosine"  # cosine | constant, after warm-up
    min_lr: float = 0.0  # learning rate at the end of the cosine
    grad_clip: float | None = None  # max global gradient norm; None = no clipping
    precision: str = "fp32"  # fp32 | bf16 (autocast; bf16 is the GPU choice)
    compile: bool = False  # torch.compile the training step
    ckpt_every: int = 1000  # write run_dir/checkpoints/last.pt every N steps (and at the end)
    log_every: int = 50  # average and log metrics every N steps
    seed: int = 0  # global seed (rank r uses seed + r)
    device: str = "auto"  # auto | cpu | cuda
    num_workers: int = 4  # data-loader worker processes (used by the entry points that build loaders)
    resume: bool = True  # continue from run_dir/checkpoints/last.pt when it exists
    find_unused_parameters: bool = False  # DDP: set when some trainable parameters get no gradient
    dist_timeout_s: float = 600.0  # DDP: how long a rank waits for the others to join (and for a collective)
    sync_batchnorm: bool = True  # DDP on CUDA: SyncBatchNorm (MoCo v3 ResNets use it)
    progress: bool = True  # tqdm progress bar on the main rank
    extra: dict[str, Any] = field(default_factory=dict)  # free-form settings recorded with the run

    def __post_init__(self):
        _choice("optimizer", self.optimizer, OPTIMIZERS)
        _choice("schedule", self.schedule, SCHEDULES)
        _choice("precision", self.precision, PRECISIONS)
        _choice("device", self.device, DEVICES)
        self.betas = (float(self.betas[0]), float(self.betas[1]))
        for key in ("max_steps", "ckpt_every", "log_every"):
            if int(getattr(self, key)) < 1:
                raise ConfigError(f"trainer.{key} must be >= 1, got {getattr(self, key)}")
        if self.warmup_steps < 0:
            raise ConfigError(f"trainer.warmup_steps must be >= 0, got {self.warmup_steps}")
        if not float(self.dist_timeout_s) > 0:
            raise ConfigError(f"trainer.dist_timeout_s must be > 0 seconds, got {self.dist_timeout_s}")

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> TrainerConfig:
        """Build from a (Hydra) mapping; unknown keys fail with the list of valid ones."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise ConfigError(
                f"unknown trainer option(s) {', '.join(unknown)}; choices: {', '.join(sorted(names))}"
            )
        return cls(**dict(values))

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["betas"] = list(self.betas)
        return d


#: The Hydra schema of the ``trainer`` config group: TrainerConfig's keys and types, without ``extra`` (free-form,
#: set from code). ``r900ssl/configs/trainer/default.yaml`` starts from it, so a misspelt ``trainer.*`` key fails at compose
#: time and a value of the wrong type is converted or refused there.
TRAINER_SCHEMA = dataclasses.make_dataclass(
    "TrainerSchema",
    [
        (f.name, typing.get_type_hints(TrainerConfig)[f.name], field(default=f.default))
        for f in dataclasses.fields(TrainerConfig)
        if f.name != "extra"
    ],
)


def register_trainer_schema() -> None:
    """Store :data:`TRAINER_SCHEMA` as ``trainer/schema`` in Hydra's ConfigStore (idempotent)."""
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(group="trainer", name="schema", node=TRAINER_SCHEMA)


register_trainer_schema()


def _choice(kind: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ConfigError(f"unknown {kind} {value!r}; choices: {', '.join(choices)}")


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda":
        if not torch.cuda.is_available():
            raise ConfigError(
                "trainer.device is 'cuda' but no CUDA device is available; use device=cpu or auto"
            )
        return torch.device("cuda", dist.local_rank())
    return torch.device("cpu")


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def rng_state() -> dict[str, Any]:
    """Every global RNG's state, in types ``torch.load(weights_only=True)`` accepts."""
    _kind, keys, pos, has_gauss, cached = np.random.get_state()
    return {
        "python": random.getstate(),
        "numpy": {
            "keys": torch.from_numpy(keys.astype(np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "cached": float(cached),
        },
        "torch": torch.get_rng_state(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
    }


def set_rng_state(state: Mapping[str, Any]) -> None:
    py = state["python"]
    random.setstate((py[0], tuple(py[1]), py[2]))
    npy = state["numpy"]
    np.random.set_state(
        ("MT19937", npy["keys"].numpy().astype(np.uint32), npy["pos"], npy["has_gauss"], npy["cached"])
    )
    torch.set_rng_state(state["torch"])
    if state.get("cuda") and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def unwrap(module: nn.Module) -> nn.Module:
    """The module inside DDP / torch.compile wrappers."""
    while True:
        if isinstance(module, nn.parallel.DistributedDataParallel):
            module = module.module
        elif hasattr(module, "_orig_mod"):
            module = module._orig_mod
        elif isinstance(module, _StepCaller):
            module = module.module
        else:
            return module


class _StepCaller(nn.Module):
    """Routes ``forward`` to ``training_step`` so DDP's hooks run whatever the module's own forward is."""

    def __init__(self, module: TrainModule):
        super().__init__()
        self.module = module

    def forward(self, batch: Any, step: int) -> dict[str, torch.Tensor]:
        return self.module.training_step(batch, step)


def to_device(batch: Any, device: torch.device) -> Any:
    if torch.is_tensor(batch):
        return batch.to(device, non_blocking=True)
    if isinstance(batch, Mapping):
        return {k: to_device(v, device) for k, v in batch.items()}
    if isinstance(batch, (list, tuple)):
        return type(batch)(to_device(v, device) for v in batch)
    return batch


def batch_size_of(batch: Any) -> int:
    """Leading dimension of the first tensor in the batch (a multi-view batch counts samples, not views)."""
    if torch.is_tensor(batch):
        return int(batch.shape[0]) if batch.ndim else 1
    values = (
        batch.values() if isinstance(batch, Mapping) else batch if isinstance(batch, (list, tuple)) else ()
    )
    for v in values:
        n = batch_size_of(v)
        if n:
            return n
    return 0


class DataStream:
    """Endless batches from an iterable or a factory, counting how many were consumed (``position``).

    * ``data`` callable with one parameter: called as ``data(position)`` at the start and whenever the
      iterator it returned is exhausted, so a loader can resume at (or reseed from) ``position``.
    * ``data`` callable without parameters: ``data()``; on resume the first ``position`` batches are
      skipped (modulo its length when it has one).
    * ``data`` iterable (list, DataLoader): ``iter(data)`` per pass; on resume it is fast-forwarded the same way.
    """

    def __init__(self, data: Iterable[Any] | Callable[..., Iterator[Any]], position: int = 0):
        self.data = data
        self.position = position
        self._takes_position = callable(data) and not isinstance(data, Iterable) and _takes_one_arg(data)
        self._it = self._open(skip=position)

    def _open(self, skip: int) -> Iterator[Any]:
        if self._takes_position:
            return iter(self.data(self.position))
        it = iter(self.data() if callable(self.data) and not isinstance(self.data, Iterable) else self.data)
        if skip:
            if hasattr(self.data, "__len__"):
                skip %= max(1, len(self.data))
            for _ in range(skip):
                next(it, None)
        return it

    def __iter__(self) -> DataStream:
        return self

    def __next__(self) -> Any:
        try:
            batch = next(self._it)
        except StopIteration:
            self._it = self._open(skip=0)
            try:
                batch = next(self._it)
            except StopIteration:
                raise DataError(
                    "the data source yields no batches (empty dataset or too few shards?)"
                ) from None
        self.position += 1
        return batch


def _takes_one_arg(fn: Callable[..., Any]) -> bool:
    try:
        params = [
            p
            for p in inspect.signature(fn).parameters.values()
            if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) and p.default is p.empty
        ]
    except (TypeError, ValueError):
        return False
    return len(params) >= 1


class Trainer:
    """Train ``module`` on ``data`` for ``cfg.max_steps`` steps, checkpointing into ``run_dir``.

    Args:
        module: a :class:`TrainModule`.
        cfg: :class:`TrainerConfig`.
        run_dir: directory for ``checkpoints/last.pt``, ``metrics.csv``, ``metrics.jsonl``.
        data: batches (see :class:`DataStream`), on the CPU; the trainer moves them to the device.
        batch_transform: applied to every batch on the device before ``training_step`` (GPU augmentation).
        logger: a :class:`RunLogger` (default: CSV/JSONL only, no wandb).
        on_log: ``on_log(step, metrics) -> dict | None`` on the main rank at every log step; returned
            scalars are logged too (e.g. a validation loss).
    """

    def __init__(
        self,
        module: TrainModule,
        cfg: TrainerConfig,
        run_dir: str | os.PathLike,
        data: Iterable[Any] | Callable[..., Iterator[Any]],
        *,
        batch_transform: Callable[[Any], Any] | None = None,
        logger: RunLogger | None = None,
        on_log: Callable[[int, dict[str, float]], dict[str, float] | None] | None = None,
    ):
        if not isinstance(module, TrainModule):
            raise ConfigError(f"Trainer needs a TrainModule, got {type(module).__name__}")
        self.module = module
        self.cfg = cfg
        self.run_dir = Path(run_dir)
        self.ckpt_path = self.run_dir / "checkpoints" / "last.pt"
        self.data = data
        self.batch_transform = batch_transform
        self.logger = logger or RunLogger(self.run_dir, config={"trainer": cfg.to_dict()})
        self.on_log = on_log
        self.step = 0
        self.data_position = 0
        self.device = torch.device("cpu")
        self.optimizer: torch.optim.Optimizer | None = None
        self._stop_signal: str | None = None
        self._waiting_for_data = False
        self._last_good_step: int | None = None
        self.skipped_samples: int | None = None  # samples the loader skipped (batches' ``skipped_samples``)
        self.last_metrics: dict[str, float] = {}

    # ----------------------------------------------------------------- setup
    def _setup(self) -> None:
        cfg = self.cfg
        self.device = resolve_device(cfg.device)
        dist.init_distributed(self.device, timeout_s=cfg.dist_timeout_s)
        seed_everything(cfg.seed + dist.rank())
        if dist.is_main():
            self._remove_stale_temp_files()
        module = self.module.to(self.device)
        if self.device.type == "cuda":
            torch.backends.cudnn.benchmark = True  # fixed input sizes: autotuned convolutions pay off
            # NHWC convolution weights, the layout of cuDNN's tensor-core kernels (ResNets); CPU-only
            # runs keep NCHW: on PyTorch 2.14's CPU kernels, bf16 autocast with channels_last ResNets
            # gave NaN BatchNorm statistics within three DINO steps.
            module.to(memory_format=torch.channels_last)
        if dist.world_size() > 1 and self.device.type == "cuda" and cfg.sync_batchnorm:
            module = nn.SyncBatchNorm.convert_sync_batchnorm(module)
            self.module = module
        groups = module.param_groups(cfg.weight_decay)
        for g in groups:
            wd = float(g.get("weight_decay", cfg.weight_decay))
            g["weight_decay"] = wd
            g.setdefault("lr_scale", 1.0)
            # the schedule scales each group's decay relative to the configured one (0 stays 0)
            g["wd_scale"] = wd / cfg.weight_decay if cfg.weight_decay > 0 else 0.0
        self.optimizer = build_optimizer(
            cfg.optimizer,
            groups,
            lr=cfg.lr,
            betas=cfg.betas,
            momentum=cfg.momentum,
            fused=self.device.type == "cuda" and cfg.optimizer in ("adam", "adamw"),
        )
        if cfg.resume and self.ckpt_path.exists():
            self._load_checkpoint()
        self.logger.resume_from(self.step)
        caller: nn.Module = _StepCaller(module)
        if dist.world_size() > 1:
            ids = [self.device.index] if self.device.type == "cuda" else None
            caller = nn.parallel.DistributedDataParallel(
                caller, device_ids=ids, find_unused_parameters=cfg.find_unused_parameters
            )
        if cfg.compile:
            caller = torch.compile(caller)
        self._caller = caller
        if isinstance(self.batch_transform, nn.Module):
            tensors = [*self.batch_transform.parameters(), *self.batch_transform.buffers()]
            if any(t.device != self.device for t in tensors):
                self.batch_transform.to(self.device)
            if cfg.compile:  # BatchAugment compiles its tensor kernel; its random draws stay eager
                self.batch_transform.compile()

    def _remove_stale_temp_files(self) -> None:
        """Delete temp files of atomic writes (``<name>.tmp-*``) that a killed earlier run left in ``run_dir``.

        Called at start-up, before this run writes anything, so no temp file found can be in use by it."""
        if not self.run_dir.is_dir():
            return
        for path in self.run_dir.rglob(f"*{TMP_MARK}*"):
            if path.is_file() and not path.is_symlink():
                with contextlib.suppress(OSError):
                    path.unlink()
                    log.info("removed stale temp file %s", path)

    def _set_schedules(self, step: int) -> tuple[float, float]:
        cfg = self.cfg
        lr = lr_at(
            step,
            base_lr=cfg.lr,
            max_steps=cfg.max_steps,
            warmup_steps=cfg.warmup_steps,
            schedule=cfg.schedule,
            min_lr=cfg.min_lr,
        )
        wd = cosine_value(step, start=cfg.weight_decay, end=cfg.weight_decay_end, max_steps=cfg.max_steps)
        for g in self.optimizer.param_groups:
            g["lr"] = lr * g["lr_scale"]
            g["weight_decay"] = wd * g["wd_scale"]
        return lr, wd

    # ----------------------------------------------------------- checkpoints
    def save_checkpoint(self) -> Path:
        """Write the whole run state to ``checkpoints/last.pt`` atomically (temp file + ``os.replace``)."""
        rngs = dist.all_gather_object(self._rng_state())
        skipped = self._skipped_total()
        if dist.is_main():
            state = {
                "format": CHECKPOINT_FORMAT,
                "module": unwrap(self.module).state_dict(),
                "optimizer": self.optimizer.state_dict(),
                "step": self.step,
                "data_position": self.data_position,
                "world_size": dist.world_size(),
                "rng": rngs,
                "config": self.cfg.to_dict(),
            }
            if skipped is not None:
                state["skipped_samples"] = skipped
            atomic_torch_save(state, self.ckpt_path)
        dist.barrier()
        self._last_good_step = self.step
        return self.ckpt_path

    def _load_checkpoint(self) -> None:
        state = safe_torch_load(self.ckpt_path, map_location="cpu")
        if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
            raise DataError(
                f"{self.ckpt_path} is not an r900ssl run checkpoint (format {CHECKPOINT_FORMAT!r})"
            )
        try:
            unwrap(self.module).load_state_dict(state["module"])
        except RuntimeError as err:
            first = str(err).strip().splitlines()[0]
            raise DataError(
                f"{self.ckpt_path} does not match this model ({first}); use a new run_dir"
            ) from None
        self.optimizer.load_state_dict(state["optimizer"])
        self.step = int(state["step"])
        self.data_position = int(state["data_position"])
        self._last_good_step = self.step
        if "skipped_samples" in state:  # the global count, carried on by the main rank
            self.skipped_samples = int(state["skipped_samples"]) if dist.is_main() else 0
        log.info("resumed from step %d (%s)", self.step, self.ckpt_path)
        rngs = state["rng"]
        if len(rngs) == dist.world_size():
            self._set_rng_state(rngs[dist.rank()])
        else:  # another number of processes: fresh but still deterministic streams
            seed_everything(self.cfg.seed + dist.rank() + 1_000_003 * self.step)

    def _generators(self) -> dict[str, torch.Generator]:
        """Private generators of the module and the batch transform (e.g. augmentation RNGs): run state too."""
        found = {}
        for owner_name, owner in (("module", self.module), ("batch_transform", self.batch_transform)):
            if not isinstance(owner, nn.Module):
                continue
            for name, sub in owner.named_modules():
                gen = getattr(sub, "generator", None)
                if isinstance(gen, torch.Generator) and gen.device.type == "cpu":
                    found[f"{owner_name}.{name}".rstrip(".")] = gen
        return found

    def _rng_state(self) -> dict[str, Any]:
        state = rng_state()
        state["generators"] = {k: g.get_state() for k, g in self._generators().items()}
        return state

    def _set_rng_state(self, state: Mapping[str, Any]) -> None:
        set_rng_state(state)
        saved = state.get("generators", {})
        for key, gen in self._generators().items():
            if key in saved:
                gen.set_state(saved[key])

    # ----------------------------------------------------------------- signals
    @contextlib.contextmanager
    def _preemption_handlers(self):
        """SIGTERM (SLURM preemption), SIGINT (Ctrl-C), SIGUSR1 and SIGUSR2 (submitit's timeout/preemption
        signal) set a flag.

        The step in flight finishes, the state is saved, then a handler that was installed before ours
        (submitit's, which requeues the job) is called; without one, ``TrainingPreempted`` is raised.
        While the trainer waits for data no step is in flight, and a loader may block for ever (a shard
        that never arrives): then, on one process, the handler raises at once and the trainer saves what
        exists. With several processes the others may be inside a step (a collective save would hang), so
        a rank stops on its own only when its wait outlasts :data:`STUCK_WAIT_S` (SIGALRM), keeping the
        last checkpoint.
        """
        self._previous_handlers = {}

        def handler(signum, frame):
            self._stop_signal = signal.Signals(signum).name
            self._stop_frame = frame
            if self._waiting_for_data:
                if dist.world_size() == 1:
                    self._waiting_for_data = False
                    raise _StopWhileWaiting
                _arm_stuck_timer()

        def stuck(signum, frame):
            if self._waiting_for_data and self._stop_signal is not None:
                self._waiting_for_data = False
                raise _StopWhileWaiting

        if _in_main_thread():
            for name in PREEMPT_SIGNALS:
                sig = getattr(signal, name, None)
                if sig is not None:
                    self._previous_handlers[sig] = signal.signal(sig, handler)
            if dist.world_size() > 1 and hasattr(signal, "SIGALRM"):
                self._alarm_handler = signal.signal(signal.SIGALRM, stuck)
        try:
            yield
        finally:
            for sig, previous in self._previous_handlers.items():
                signal.signal(sig, previous)
            if getattr(self, "_alarm_handler", None) is not None:
                signal.setitimer(signal.ITIMER_REAL, 0)
                signal.signal(signal.SIGALRM, self._alarm_handler)
                self._alarm_handler = None

    def _chain_previous_handler(self) -> None:
        sig = getattr(signal, self._stop_signal or "", None)
        previous = self._previous_handlers.get(sig) if sig is not None else None
        if callable(previous) and previous not in (signal.default_int_handler,):
            signal.signal(sig, previous)
            previous(sig, getattr(self, "_stop_frame", None))

    def _next_batch(self, stream: DataStream) -> Any:
        """The next batch; a stop signal during the wait raises :class:`_StopWhileWaiting` (see the handler)."""
        if self._stop_signal is not None:
            if dist.world_size() == 1:
                raise _StopWhileWaiting  # a signal seen during an earlier step: stop before waiting again
            _arm_stuck_timer()
        self._waiting_for_data = True
        try:
            batch = next(stream)
        finally:
            self._waiting_for_data = False
        if isinstance(batch, Mapping) and "skipped_samples" in batch:
            self.skipped_samples = (self.skipped_samples or 0) + int(batch["skipped_samples"])
        return batch

    def _skipped_total(self) -> int | None:
        """Samples skipped by the loader so far, summed over ranks (None when the data does not count them)."""
        if dist.world_size() == 1:
            return self.skipped_samples
        counts = dist.all_gather_object(self.skipped_samples)
        known = [c for c in counts if c is not None]
        return sum(known) if known else None

    def _stopped_while_waiting(self) -> TrainingPreempted:
        """Save the state of the last finished step (one process; with several, a collective save could
        meet ranks that are inside a step, so the last checkpoint is kept) and build the stop."""
        if dist.world_size() == 1 and self.optimizer is not None:
            self.save_checkpoint()
        self._chain_previous_handler()
        return self._preempted(self.step if dist.world_size() == 1 else self._last_good_step or 0)

    def _preempted(self, saved_step: int) -> TrainingPreempted:
        interrupted = self._stop_signal == "SIGINT"
        code = INTERRUPTED_EXIT_CODE if interrupted else PREEMPTED_EXIT_CODE
        where = (
            f"run state saved to {self.ckpt_path}"
            if self.ckpt_path.exists()
            else "no checkpoint was written yet"
        )
        return TrainingPreempted(
            f"stopped at step {saved_step}; rerun to resume ({self._stop_signal}; {where}; exit code {code})",
            saved_step,
            self.ckpt_path,
            exit_code=code,
        )

    def _stop_requested(self) -> bool:
        """Whether a preemption signal arrived here or, under DDP, on any rank.

        Under DDP it is called at log steps only (and at the last step): the collective that tells every
        rank about one rank's signal costs a host-device synchronisation, so a signal is acted on at the
        next log step (at most ``log_every - 1`` steps late; SLURM's and submitit's grace periods are
        minutes). A single process checks its own flag after every step.
        """
        flag = self._stop_signal is not None
        if dist.world_size() > 1:  # one rank's signal stops all ranks at the same step
            t = torch.tensor(
                [1.0 if flag else 0.0],
                device=self.device if dist.is_dist() and torch.distributed.get_backend() == "nccl" else "cpu",
            )
            torch.distributed.all_reduce(t)
            flag = bool(t.item() > 0)
            if flag and self._stop_signal is None:
                self._stop_signal = "a signal on another rank"
        return flag

    # -------------------------------------------------------------------- loop
    def fit(self) -> dict[str, Any]:
        """Train to ``max_steps`` (or resume and finish); returns the last logged metrics plus ``step``.

        Raises:
            TrainingDiverged: the loss became NaN/inf (the last good checkpoint is kept).
            TrainingPreempted: SIGTERM/SIGUSR1 arrived; the state was saved at the end of that step.
        """
        self._setup()
        cfg = self.cfg
        window: dict[str, list[torch.Tensor]] = {}
        samples = 0
        data_time = 0.0
        t_window = time.perf_counter()
        autocast = torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=cfg.precision == "bf16")
        bar = _progress(cfg, self.step)
        self.logger.start_wandb()
        module = self.module
        module.train()
        try:
            with self._preemption_handlers():
                self._waiting_for_data = True  # opening the stream may already wait (fast-forward on resume)
                try:
                    stream = DataStream(self.data, self.data_position)
                finally:
                    self._waiting_for_data = False
                while self.step < cfg.max_steps:
                    step = self.step
                    t0 = time.perf_counter()
                    batch = self._next_batch(stream)
                    data_time += time.perf_counter() - t0
                    batch = to_device(batch, self.device)
                    if self.batch_transform is not None:
                        with torch.no_grad():
                            batch = self.batch_transform(batch)
                    samples += batch_size_of(batch)
                    lr, wd = self._set_schedules(step)
                    with autocast:
                        out = self._caller(batch, step)
                    if not isinstance(out, Mapping) or "loss" not in out:
                        raise ConfigError(
                            f"{type(module).__name__}.training_step must return a dict with 'loss'"
                        )
                    loss = out["loss"]
                    loss.backward()
                    module.on_after_backward(step)
                    if cfg.grad_clip:
                        norm = torch.nn.utils.clip_grad_norm_(module.parameters(), cfg.grad_clip)
                        window.setdefault("grad_norm", []).append(norm.detach())
                    self.optimizer.step()
                    self.optimizer.zero_grad(set_to_none=True)
                    module.on_step_end(step, cfg.max_steps)
                    for key, value in out.items():
                        if torch.is_tensor(value) and value.numel() == 1:
                            window.setdefault(key, []).append(value.detach().float().reshape(()))
                    self.step = step + 1
                    self.data_position = stream.position
                    if bar is not None:
                        bar.update(1)
                    # Nothing above reads a value back from the device: the metrics stay device tensors
                    # until a log step, and the stop flag (a collective under DDP) is read at log steps.
                    log_now = self.step % cfg.log_every == 0 or self.step == cfg.max_steps
                    # One process reads its own flag every step (no device read); under DDP the flag is a
                    # collective, so it is read at log steps only.
                    stop = (log_now or dist.world_size() == 1) and self._stop_requested()
                    ckpt_now = self.step % cfg.ckpt_every == 0 or self.step == cfg.max_steps or stop
                    if log_now or ckpt_now:
                        self._check_finite(window["loss"], first_step=self.step - len(window["loss"]))
                    if log_now:
                        elapsed = max(time.perf_counter() - t_window, 1e-9)
                        keys = ["loss", *(k for k in window if k != "loss")]  # loss is the first column
                        means = torch.stack([torch.stack(window[k]).mean() for k in keys]).tolist()
                        metrics = dict(zip(keys, means))  # one device read for all the metrics
                        metrics.update(
                            lr=lr,
                            weight_decay=wd,
                            images_per_s=samples * dist.world_size() / elapsed,
                            data_wait=min(1.0, data_time / elapsed),
                        )
                        if self.on_log is not None and dist.is_main():
                            metrics.update(self.on_log(self.step, dict(metrics)) or {})
                        skipped = self._skipped_total()
                        if skipped is not None:
                            metrics["skipped_samples"] = skipped
                        self.logger.log(self.step, metrics)
                        if dist.is_main() and (bar is None or bar.disable):  # no bar (not a TTY): a log line
                            log.info("step %d/%d loss %.4g lr %.3g", self.step, cfg.max_steps, metrics["loss"], lr)
                        self.last_metrics = metrics
                        if bar is not None:
                            bar.set_postfix(loss=f"{metrics['loss']:.4g}", lr=f"{lr:.2e}")
                        window, samples, data_time, t_window = {}, 0, 0.0, time.perf_counter()
                    if ckpt_now:
                        self.save_checkpoint()
                    if stop:
                        self._chain_previous_handler()
                        raise self._preempted(self.step)
        except _StopWhileWaiting:
            raise self._stopped_while_waiting() from None
        finally:
            if bar is not None:
                bar.close()
            self.logger.close()
        result = {**self.last_metrics, "step": self.step, "checkpoint": str(self.ckpt_path)}
        if self.skipped_samples is not None:
            result["skipped_samples"] = self.last_metrics.get("skipped_samples", self.skipped_samples)
        return result

    def _check_finite(self, losses: list[torch.Tensor], first_step: int) -> None:
        values = torch.stack(losses)
        finite = torch.isfinite(values)
        local_ok = bool(finite.all())
        if dist.world_size() > 1:  # all ranks stop together, or the healthy ones would wait forever
            flag = torch.tensor([0.0 if local_ok else 1.0], device=values.device)
            torch.distributed.all_reduce(flag)
            if local_ok and flag.item() > 0:
                raise TrainingDiverged(
                    f"training diverged on another rank between steps {first_step} and {self.step}; "
                    f"last good checkpoint: {self.ckpt_path} (step {self._last_good_step})"
                )
        if local_ok:
            return
        bad = int((~finite).nonzero()[0, 0])
        kept = (
            f"last good checkpoint: {self.ckpt_path} (step {self._last_good_step})"
            if self._last_good_step is not None and self.ckpt_path.exists()
            else "no checkpoint was written yet"
        )
        raise TrainingDiverged(
            f"training diverged: loss is {values[bad].item()} at step {first_step + bad}; {kept}; "
            "lower trainer.lr, set trainer.grad_clip or use precision=fp32"
        )


def _arm_stuck_timer() -> None:
    """SIGALRM after :data:`STUCK_WAIT_S` (several processes; see ``Trainer._preemption_handlers``)."""
    if hasattr(signal, "setitimer") and signal.getitimer(signal.ITIMER_REAL)[0] == 0:
        signal.setitimer(signal.ITIMER_REAL, STUCK_WAIT_S)


def _in_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _progress(cfg: TrainerConfig, start: int):
    if not cfg.progress or not dist.is_main():
        return None
    from tqdm.auto import tqdm

    return tqdm(total=cfg.max_steps, initial=start, desc="train", dynamic_ncols=True, disable=None)


__all__ = [
    "PREEMPTED_EXIT_CODE",
    "DataStream",
    "TrainModule",
    "Trainer",
    "TrainerConfig",
    "TrainingDiverged",
    "TrainingPreempted",
]
