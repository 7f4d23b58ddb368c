"""The interface every policy head implements, and policy checkpoints.

A policy (Diffusion Policy's ``BaseImagePolicy``, robomimic's ``RolloutPolicy``) maps an observation
history in env units to a chunk of actions in env units::

    obs = {"top_rgb": (n_obs_steps, H, W, 3) uint8, "proprio": (n_obs_steps, 5) float32}
    policy.predict_action(obs) -> np.ndarray (n_action_steps, 5)   # [x, y, z, yaw, gripper]

BC-GMM has ``n_obs_steps = n_action_steps = 1``; Diffusion Policy 2 and 8. A runner executes the
``n_action_steps`` actions, then asks again (re-plans); ``reset()`` is called at each episode start.

What training reads from a head (``r900ssl.policies.fitting``, the one training path):

- ``horizon``: steps of one training window (its first ``n_obs_steps`` are the observation history, all
  of them the action chunk); by default ``n_obs_steps - 1 + n_action_steps``, the executed chunk.
  Diffusion Policy denoises a longer sequence (16) than it executes (8) and says so.
- ``supports_cached_features``: whether the head may train on per-frame encoder features computed once
  (``obs["feature"]`` instead of ``top_rgb``); false by default, true for BC-GMM on a frozen encoder.
The normaliser (fitted on the training set) is a sub-module, so it is saved in the checkpoint.

Training goes through the one trainer (``r900ssl.engine.trainer``): a policy is a ``TrainModule``
whose ``training_step(batch, step)`` returns ``{"loss": ..., ...}``.

A policy checkpoint is a plain dict loadable with ``torch.load(weights_only=True)``::

    {"format": "r900ssl.policy/1", "policy": "bc_gmm", "config": {...}, "state_dict": {...}, "meta": {...}}

``config`` holds the constructor arguments (plain values), so ``load_policy`` rebuilds the exact
architecture, including the encoder (whose weights are in ``state_dict``; the original encoder
checkpoint file is not needed any more).
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import torch

from r900ssl.engine.trainer import TrainModule
from r900ssl.errors import ConfigError, DataError, R900Error
from r900ssl.io import atomic_torch_save, safe_torch_load, to_plain
from r900ssl.policies.normalize import Normalizer
from r900ssl.spec import ACTION_DIM, PROPRIO_DIM

if TYPE_CHECKING:
    from r900ssl.policies.saliency_target import SaliencySetup

CHECKPOINT_FORMAT = "r900ssl.policy/1"


class Policy(TrainModule):
    """Base class of policy heads. Subclasses set ``name`` (their registry key) and implement
    :meth:`predict_action` and ``training_step``.

    ``config`` must be the keyword arguments that rebuild this policy with ``build_policy(name, **config)``.
    A head of the package keeps its options in a :class:`~r900ssl.policies.config.HeadConfig` subclass,
    ``config_class``, and passes its ``to_dict()`` here.
    """

    name: ClassVar[str] = ""
    config_class: ClassVar[type | None] = None  # the head's HeadConfig subclass, when it has one
    n_obs_steps: int = 1
    n_action_steps: int = 1

    def __init__(self, config: dict[str, Any]):
        super().__init__()
        self.config = dict(config)
        # Widths come from the data (train_policy passes them); the simulator's 5-D is the default.
        self.action_dim = int(self.config.get("action_dim") or ACTION_DIM)
        self.proprio_dim = int(self.config.get("proprio_dim") or PROPRIO_DIM)
        self.normalizer = Normalizer({"action": self.action_dim, "proprio": self.proprio_dim})

    @property
    def horizon(self) -> int:
        """Steps of one training window: the observation history and the executed actions after it."""
        return int(self.n_obs_steps) - 1 + int(self.n_action_steps)

    @property
    def supports_cached_features(self) -> bool:
        """Whether training may feed cached per-frame features (``obs["feature"]``) instead of frames:
        only sound when the encoder never changes (frozen) and sees each frame as it was stored."""
        return False

    # --- inference -----------------------------------------------------------------------------
    def predict_action(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """``obs`` in env units -> ``(n_action_steps, 5)`` float32 actions in env units."""
        raise NotImplementedError

    def predict_action_batch(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """Optional batched form: ``obs`` tensors with a leading batch dim (``top_rgb`` (B, n_obs, H, W, 3)
        uint8 or cached ``feature`` (B, n_obs, D), ``proprio`` (B, n_obs, 5)) -> (B, n_action_steps, 5).
        PE evaluation uses it when a head provides it, else it calls :meth:`predict_action` per sample."""
        raise NotImplementedError

    def reset(self, seed: int | None = None) -> None:
        """Clear any per-episode state (observation queues); ``seed`` reseeds action sampling so a
        rollout is reproducible. Called at each episode start."""

    def saliency_target(self, obs: dict[str, np.ndarray], component: int | None, **kw: Any) -> SaliencySetup:
        """What FullGrad explains for this head on ``obs`` (env units, this policy's layout): the scalar
        ``component`` (action index 0..4, or ``None`` for the L2 norm) of its own prediction as a
        differentiable function of the current frame's pixels (``r900ssl.eval.saliency``)."""
        raise ConfigError(f"policy {self.name!r} defines no saliency target (saliency_target)")

    def check_obs(self, obs: dict[str, np.ndarray]) -> None:
        """Raise a one-line :class:`DataError` if ``obs`` does not have this policy's layout."""
        for key in ("top_rgb", "proprio"):
            if key not in obs:
                raise DataError(
                    f"observation lacks {key!r}; expected keys top_rgb, proprio, found {sorted(obs)}"
                )
        rgb, prop = np.asarray(obs["top_rgb"]), np.asarray(obs["proprio"])
        if rgb.ndim != 4 or rgb.shape[0] != self.n_obs_steps or rgb.shape[-1] != 3:
            raise DataError(
                f"top_rgb must be ({self.n_obs_steps}, H, W, 3) uint8; found shape {tuple(rgb.shape)}"
            )
        if prop.shape != (self.n_obs_steps, self.proprio_dim):
            raise DataError(
                f"proprio must be ({self.n_obs_steps}, {self.proprio_dim}); found shape {tuple(prop.shape)}"
            )

    # --- normaliser -----------------------------------------------------------------------------
    def set_normalizer(self, normalizer: Normalizer) -> None:
        """Install the statistics fitted on the training set (``DemoDataset.get_normalizer()``); fields
        this policy does not normalise (e.g. cached ``feature`` for a head that encodes images) are ignored."""
        self.normalizer.load_from(normalizer, fields=list(self.normalizer.fields))

    # --- checkpoints ----------------------------------------------------------------------------
    def checkpoint(self, meta: dict[str, Any] | None = None) -> dict[str, Any]:
        return {
            "format": CHECKPOINT_FORMAT,
            "policy": self.name,
            "config": to_plain(self.config),
            "state_dict": {k: v.detach().cpu() for k, v in self.state_dict().items()},
            "meta": to_plain(meta or {}),
        }

    def save(self, path: str | os.PathLike, meta: dict[str, Any] | None = None) -> Path:
        """Write the policy checkpoint atomically (temp file + ``os.replace``)."""
        path = Path(path)
        atomic_torch_save(self.checkpoint(meta), path)
        return path

    def load_weights(self, state_dict: dict[str, torch.Tensor], source: str = "checkpoint") -> None:
        """``load_state_dict`` that names the first mismatching parameter in one line."""
        own = self.state_dict()
        missing = [k for k in own if k not in state_dict]
        unexpected = [k for k in state_dict if k not in own]
        if missing or unexpected:
            raise R900Error(
                f"{source} does not fit this {self.name} policy: expected parameter "
                f"{(missing or ['-'])[0]!r}, found {(unexpected or ['-'])[0]!r} "
                f"({len(missing)} missing, {len(unexpected)} unexpected)"
            )
        for k, v in state_dict.items():
            if tuple(v.shape) != tuple(own[k].shape):
                raise R900Error(
                    f"{source} does not fit this {self.name} policy: parameter {k!r} expected shape "
                    f"{tuple(own[k].shape)}, found {tuple(v.shape)}"
                )
        self.load_state_dict(state_dict)


def read_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """Load and validate a policy checkpoint dict (``weights_only=True``: no code runs on load)."""
    path = Path(path)
    if not path.is_file():
        raise R900Error(f"policy checkpoint {str(path)!r} does not exist")
    ckpt = safe_torch_load(path, map_location="cpu")
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        found = (
            ckpt.get("format", f"keys {sorted(ckpt)[:5]}") if isinstance(ckpt, dict) else type(ckpt).__name__
        )
        raise R900Error(
            f"{str(path)!r} is not a policy checkpoint: expected format {CHECKPOINT_FORMAT!r}, found {found!r}"
        )
    return ckpt


def load_policy(path: str | os.PathLike, expect: str | None = None, map_location: str = "cpu") -> Policy:
    """Rebuild a policy from its checkpoint. ``expect`` (a registry name) guards against loading the
    wrong head: ``checkpoint 'p.pt' holds a 'diffusion' policy; expected 'bc_gmm'``."""
    from r900ssl.policies import POLICIES, load_all

    ckpt = read_checkpoint(path)
    name = ckpt["policy"]
    if expect is not None and name != expect:
        raise R900Error(f"checkpoint {str(path)!r} holds a {name!r} policy; expected {expect!r}")
    if name not in POLICIES:  # import only the head's own module when it is named after it (fast workers)
        try:
            importlib.import_module(f"r900ssl.policies.{name}")
        except ImportError:
            pass
    if name not in POLICIES:
        load_all()
    policy = POLICIES.build(name, **_for_rebuild(dict(ckpt["config"])))
    policy.load_weights(ckpt["state_dict"], source=f"checkpoint {str(path)!r}")
    policy.checkpoint_meta = ckpt.get("meta", {})
    return policy.to(map_location).eval()


def _for_rebuild(config: dict[str, Any]) -> dict[str, Any]:
    """The encoder weights are inside the policy's state_dict: do not re-read the encoder file."""
    enc = config.get("encoder")
    if isinstance(enc, dict) and enc.get("checkpoint"):
        config = {**config, "encoder": {**enc, "checkpoint": None}}
    return config


