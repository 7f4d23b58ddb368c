"""Demonstration windows for policy training: observation history + action chunk.

Each item is one window of an episode, sampled as Diffusion Policy's ``SequenceSampler`` does: a
window of ``horizon`` consecutive steps starting at ``s``; its first ``n_obs_steps`` steps are the
observation history, and all ``horizon`` steps are the action chunk. Windows may start up to
``pad_before = n_obs_steps - 1`` steps before the episode and end ``pad_after`` steps after it;
out-of-range steps repeat the first / last step (edge padding). BC-GMM uses ``n_obs_steps = horizon = 1``
(one item per time step); Diffusion Policy uses 2 and 16 (with ``pad_after = n_action_steps - 1``).

Item layout (tensors, env units; the policy normalises)::

    {"obs": {"top_rgb": (n_obs_steps, H, W, 3) uint8, "proprio": (n_obs_steps, 5) float32},
     "action": (horizon, 5) float32,
     "episode": int, "t": int}            # index of the episode and of the current (last obs) step

With ``attach_features`` (cached encoder features, see ``features.py``), ``obs`` carries
``"feature": (n_obs_steps, D)`` instead of ``top_rgb`` and no image is read.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from r900ssl.errors import ConfigError, DataError
from r900ssl.policies.normalize import FieldNormalizer, Normalizer
from r900ssl.spec import ACTION_DIM, PROPRIO_DIM

CAMERAS = ("top", "bottom")
# A step is idle when nothing moved over it: fingertip < 0.2 mm, yaw < 0.005 rad, opening < 0.01.
# The scripted expert's pauses (and a person's) are such steps; see DemoDataset(skip_idle=...).
IDLE_TOLERANCE = np.array([2e-4, 2e-4, 2e-4, 5e-3, 1e-2], dtype=np.float32)


@dataclass
class DemoEpisode:
    """One demonstration: its source file, name, low-dimensional arrays and (optionally) frames."""

    path: str
    name: str
    proprio: np.ndarray  # (n, 5) float32
    actions: np.ndarray  # (n, 5) float32
    attrs: dict[str, Any] = field(default_factory=dict)
    frames: np.ndarray | None = None  # (n, H, W, 3) uint8 once loaded
    source: dict[str, Any] | None = None  # LeRobot / robomimic episodes: how to read frames (data.formats)

    def __len__(self) -> int:
        return int(self.actions.shape[0])

    @property
    def key(self) -> str:
        return f"{self.path}::{self.name}"


def read_demo_episodes(
    episodes: str | os.PathLike | Iterable[str | os.PathLike] | Sequence[DemoEpisode],
    only_success: bool = False,
    fmt: str = "auto",
    keys: dict[str, Any] | None = None,
) -> list[DemoEpisode]:
    """Read the low-dimensional part of every episode (no images) and validate the sizes.

    ``fmt`` (``auto | r900 | lerobot | robomimic``) and the key map ``keys`` (``top``, ``proprio``,
    ``actions``; see :mod:`r900ssl.data.formats`) read LeRobot folders and robomimic files; their
    actions and proprio may have any width, the same in every episode."""
    if isinstance(episodes, (list, tuple)) and episodes and isinstance(episodes[0], DemoEpisode):
        _validate_all(list(episodes))
        return list(episodes)
    from r900ssl.data.episodes import EpisodeReader, episode_files
    from r900ssl.data.formats import read_episodes, resolve_format

    if isinstance(episodes, (list, tuple)) and not episodes:
        raise DataError("the demonstration set is empty: found 0 episode paths; expected at least one")
    if resolve_format(episodes, fmt) != "r900":
        out = [DemoEpisode(path=e.path, name=e.name, proprio=e.proprio, actions=e.actions, attrs=e.attrs,
                           source=e.source) for e in read_episodes(episodes, fmt, keys)]
        out = [d for d in out if not only_success or bool(d.attrs.get("success", False))]
        if not out:
            raise DataError(f"the demonstration set {_describe(episodes)} is empty: found 0 episodes")
        _validate_all(out)
        return out
    files = [str(f) for f in episode_files(episodes)]
    out: list[DemoEpisode] = []
    for f in files:
        reader = EpisodeReader(f)
        for name in reader.names():
            attrs = reader.attrs(name)
            if only_success and not bool(attrs.get("success", False)):
                continue
            ep = reader.load(name, fields=("proprio", "actions"))
            demo = DemoEpisode(
                path=f,
                name=name,
                proprio=np.asarray(ep.proprio, dtype=np.float32),
                actions=np.asarray(ep.actions, dtype=np.float32),
                attrs=dict(attrs),
            )
            _validate(demo)
            out.append(demo)
    if not out:
        what = "successful episodes" if only_success else "episodes"
        raise DataError(
            f"the demonstration set {_describe(episodes)} is empty: found 0 {what} in {len(files)} file(s)"
        )
    return out


def _validate_all(episodes: list[DemoEpisode]) -> None:
    """Every episode valid, with the action and proprio widths of the first one."""
    first = episodes[0]
    for ep in episodes:
        dims = None if ep.source is None else (first.actions.shape[-1], first.proprio.shape[-1])
        _validate(ep, dims)


def _validate(ep: DemoEpisode, dims: tuple[int, int] | None = None) -> None:
    """Check sizes; ``dims`` = (action, proprio) widths for foreign data, else the simulator's 5-D."""
    where = f"episode {ep.name!r} in {ep.path!r}"
    action_dim, proprio_dim = dims or (ACTION_DIM, PROPRIO_DIM)
    what = "" if dims else " [x, y, z, yaw, gripper]"
    for label, arr, dim in (("actions", ep.actions, action_dim), ("proprio", ep.proprio, proprio_dim)):
        if arr.ndim != 2 or arr.shape[1] != dim:
            found = arr.shape[1] if arr.ndim == 2 else f"shape {tuple(arr.shape)}"
            raise DataError(f"{where}: {label} have size {found} per step; expected {dim}{what}")
    if len(ep.actions) == 0:
        raise DataError(f"{where} has 0 steps; expected at least 1")
    if len(ep.proprio) != len(ep.actions):
        raise DataError(
            f"{where}: {len(ep.proprio)} proprio steps but {len(ep.actions)} actions; expected equal"
        )


def idle_steps(proprio: np.ndarray, tolerance: np.ndarray = IDLE_TOLERANCE) -> np.ndarray:
    """(n,) bool: step ``t`` is idle when the proprio did not change from ``t`` to ``t + 1``.

    Why skip them for a one-step policy (BC-GMM): with absolute position targets a pause is the action
    "stay where you are" at the very state from which the demonstration later moves on. A policy that
    sees only the current observation cannot tell the two apart; whenever it predicts "stay" the
    closed loop reaches a fixed point it never leaves (measured: the overfit policy parked above the
    cube, or at the top of the lift, for the rest of the episode). Dropping idle steps keeps every
    step that moved anything, finger closing included (the opening changes), as the no-op filtering
    of demonstrations in OpenVLA's LIBERO data. The last step has no successor and is kept.
    """
    proprio = np.asarray(proprio, dtype=np.float32)
    if proprio.ndim == 2 and proprio.shape[1] != len(tolerance):  # other robots: idle = nothing changed
        tolerance = np.full(proprio.shape[1], 1e-6, dtype=np.float32)
    idle = np.zeros(len(proprio), dtype=bool)
    if len(proprio) > 1:
        idle[:-1] = (np.abs(np.diff(proprio, axis=0)) < tolerance).all(axis=1)
    return idle


def relative_actions(actions: np.ndarray, proprio: np.ndarray) -> np.ndarray:
    """``actions`` with their first ``min(action_dim, proprio_dim)`` dimensions minus the proprio's.

    For the simulator both are ``[x, y, z, yaw, gripper]``-shaped, so the first four become the move
    from the current pose to the commanded target; which dimensions a head actually reads this way is
    the head's choice (BC-GMM ``relative_dims``)."""
    out = np.array(actions, dtype=np.float32, copy=True)
    k = min(out.shape[-1], np.shape(proprio)[-1])
    out[..., :k] -= np.asarray(proprio, dtype=np.float32)[..., :k]
    return out


def _describe(episodes: Any) -> str:
    if isinstance(episodes, (str, os.PathLike)):
        return repr(str(episodes))
    items = list(episodes) if episodes is not None else []
    return "[]" if not items else repr([str(i) for i in items][:3])


class RandomBatches:
    """Endless random batches for the trainer: ``RandomBatches(ds, 100, seed)(position)`` -> iterator.

    The sampling stream is seeded from ``seed`` and the trainer's ``position`` (batches consumed so far),
    so a resumed run draws the batches an uninterrupted run would have drawn next. Cached-feature
    datasets are stacked into tensors once (fast indexing); image datasets go through a DataLoader.
    """

    def __init__(self, dataset: DemoDataset, batch_size: int, seed: int = 0, num_workers: int = 0):
        if len(dataset) == 0:
            raise DataError("the training set has 0 windows; expected at least 1")
        self.dataset, self.batch_size, self.seed, self.num_workers = (
            dataset,
            int(batch_size),
            int(seed),
            int(num_workers),
        )
        self._tensors = dataset.window_tensors() if dataset.feature_dim is not None else None

    def __call__(self, position: int):
        g = torch.Generator().manual_seed(self.seed * 1_000_003 + int(position))
        if self._tensors is not None:
            return self._from_tensors(g)
        from r900ssl.data.loader import ignore_sigint

        sampler = torch.utils.data.RandomSampler(self.dataset, replacement=True, num_samples=10**9, generator=g)
        return iter(torch.utils.data.DataLoader(
            self.dataset, batch_size=self.batch_size, sampler=sampler, num_workers=self.num_workers,
            persistent_workers=False, drop_last=True,
            worker_init_fn=ignore_sigint if self.num_workers > 0 else None))

    def _from_tensors(self, g: torch.Generator):
        t = self._tensors
        n = t["action"].shape[0]
        while True:
            idx = torch.randint(0, n, (self.batch_size,), generator=g)
            yield {"obs": {k: v[idx] for k, v in t["obs"].items()}, "action": t["action"][idx]}


def _resize(frames: np.ndarray, size: int | None) -> np.ndarray:
    if size is None or (frames.shape[1] == size and frames.shape[2] == size):
        return frames
    import cv2

    return np.stack([cv2.resize(f, (size, size), interpolation=cv2.INTER_AREA) for f in frames])


class DemoDataset(Dataset):
    """Windows over demonstration episodes (see the module docstring).

    >>> ds = DemoDataset("demos/", n_obs_steps=1, horizon=1, image_size=64)  # doctest: +SKIP
    >>> train, val = ds.split(val_fraction=0.1, seed=0)                         # doctest: +SKIP
    >>> policy.set_normalizer(train.get_normalizer())                           # doctest: +SKIP
    """

    def __init__(
        self,
        episodes: str | os.PathLike | Iterable[str | os.PathLike] | Sequence[DemoEpisode],
        n_obs_steps: int = 1,
        horizon: int = 1,
        camera: str = "top",
        image_size: int | None = None,
        pad_after: int | None = None,
        only_success: bool = False,
        preload_images: bool = True,
        skip_idle: bool = False,
        fmt: str = "auto",
        keys: dict[str, Any] | None = None,
        until_success: bool = False,
    ):
        if camera not in CAMERAS:
            raise ConfigError(f"unknown camera {camera!r}; choices: {', '.join(CAMERAS)}")
        if n_obs_steps < 1 or horizon < n_obs_steps:
            raise ConfigError(
                f"need 1 <= n_obs_steps <= horizon; found n_obs_steps={n_obs_steps}, horizon={horizon}"
            )
        self.n_obs_steps = int(n_obs_steps)
        self.horizon = int(horizon)
        self.camera = camera
        self.image_size = image_size
        self.pad_before = self.n_obs_steps - 1
        # Default: every step of an episode is once the "current" observation of some window.
        self.pad_after = self.horizon - self.n_obs_steps if pad_after is None else int(pad_after)
        self.only_success = only_success
        self.preload_images = preload_images
        self.skip_idle = bool(skip_idle)
        self.until_success = bool(until_success)
        self.episodes = read_demo_episodes(episodes, only_success=only_success, fmt=fmt, keys=keys)
        self._features: list[torch.Tensor] | None = None
        self._index = self._build_index()

    # --- indexing -------------------------------------------------------------------------------
    def _build_index(self) -> np.ndarray:
        """Rows ``(episode, start)``: window covers steps start .. start + horizon - 1 (clamped).

        ``until_success``: no window whose current step comes after the episode's ``success_step`` (the
        step that completed the task, recorded by the simulator's generator). The generator records on
        through the release and the retreat so that the camera detector can judge, while a rollout ends
        at success: those steps teach a one-step policy to go back to the start pose from states that
        look like the start. Episodes without the attribute are
        kept whole."""
        rows = []
        for e, ep in enumerate(self.episodes):
            n = len(ep)
            last_start = max(n - self.horizon + self.pad_after, -self.pad_before)
            idle = idle_steps(ep.proprio) if self.skip_idle else None
            last_current = n - 1
            if self.until_success and ep.attrs.get("success_step") is not None:
                last_current = int(ep.attrs["success_step"])
            for s in range(-self.pad_before, last_start + 1):
                current = max(0, s + self.n_obs_steps - 1)
                if current > last_current or (idle is not None and idle[current]):
                    continue
                rows.append((e, s))
        return np.asarray(rows, dtype=np.int64).reshape(-1, 2)

    def __len__(self) -> int:
        return len(self._index)

    def window(self, i: int) -> tuple[int, np.ndarray]:
        """Episode index and the clamped step indices of window ``i`` (length ``horizon``)."""
        e, s = self._index[i]
        n = len(self.episodes[e])
        return int(e), np.clip(np.arange(s, s + self.horizon), 0, n - 1)

    def __getitem__(self, i: int) -> dict[str, Any]:
        e, steps = self.window(i)
        ep = self.episodes[e]
        obs_steps = steps[: self.n_obs_steps]
        obs: dict[str, torch.Tensor] = {"proprio": torch.from_numpy(ep.proprio[obs_steps])}
        if self._features is not None:
            obs["feature"] = self._features[e][torch.from_numpy(obs_steps)]
        else:
            obs["top_rgb"] = torch.from_numpy(np.ascontiguousarray(self.frames(e)[obs_steps]))
        return {
            "obs": obs,
            "action": torch.from_numpy(ep.actions[steps]),
            "episode": e,
            "t": int(obs_steps[-1]),
        }

    # --- frames ---------------------------------------------------------------------------------
    def frames(self, e: int) -> np.ndarray:
        """All frames of episode ``e`` at ``image_size`` (read once and kept when ``preload_images``)."""
        ep = self.episodes[e]
        if ep.frames is not None:
            return ep.frames
        field_name = f"{self.camera}_rgb"
        if ep.source is not None:  # LeRobot / robomimic: the key map's camera is the policy's camera
            from r900ssl.data.formats import load_frames

            frames = load_frames(ep.path, ep.source)
        else:
            frames = getattr(self._reader(ep.path).load(ep.name, fields=(field_name,)), field_name)
        if frames is None:
            raise DataError(f"episode {ep.name!r} in {ep.path!r} has no {field_name!r} frames")
        frames = np.asarray(frames)
        if frames.shape[0] != len(ep):
            raise DataError(
                f"episode {ep.name!r} in {ep.path!r}: {frames.shape[0]} {self.camera} frames but {len(ep)} "
                "actions; expected equal"
            )
        frames = _resize(frames, self.image_size)
        if self.preload_images:
            ep.frames = frames
        return frames

    def _reader(self, path: str):
        from r900ssl.data.episodes import EpisodeReader

        readers = self.__dict__.setdefault("_readers", {})
        if path not in readers:
            readers[path] = EpisodeReader(path)
        return readers[path]

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state.pop("_readers", None)  # h5py handles do not pickle; each process reopens its own
        return state

    def attach_features(self, features: Sequence[torch.Tensor]) -> DemoDataset:
        """Use cached per-frame features (one ``(n_e, D)`` tensor per episode) instead of frames."""
        if len(features) != len(self.episodes):
            raise DataError(f"got features for {len(features)} episodes; expected {len(self.episodes)}")
        for e, (f, ep) in enumerate(zip(features, self.episodes)):
            if f.shape[0] != len(ep):
                raise DataError(f"features of episode {ep.name!r}: {f.shape[0]} rows; expected {len(ep)}")
        self._features = [torch.as_tensor(f, dtype=torch.float32) for f in features]
        return self

    @property
    def action_dim(self) -> int:
        return int(self.episodes[0].actions.shape[-1])

    @property
    def proprio_dim(self) -> int:
        return int(self.episodes[0].proprio.shape[-1])

    @property
    def feature_dim(self) -> int | None:
        return None if self._features is None else int(self._features[0].shape[-1])

    # --- statistics and splits -------------------------------------------------------------------
    def get_normalizer(self, mode: str = "minmax") -> Normalizer:
        """Action and proprio normaliser (``mode``) fitted on every step of this dataset's episodes (and
        ``action_relative``: the actions minus the proprio where both have a dimension, for heads that
        predict targets relative to the current state); with
        attached features also a per-dimension ``gaussian`` ``feature`` normaliser (as MAE's linear probe
        standardises frozen features with an affine-free BatchNorm)."""
        actions = np.concatenate([ep.actions for ep in self.episodes])
        proprio = np.concatenate([ep.proprio for ep in self.episodes])
        norm = Normalizer.fit(
            {
                "action": torch.from_numpy(actions),
                "proprio": torch.from_numpy(proprio),
                "action_relative": torch.from_numpy(relative_actions(actions, proprio)),
            },
            mode=mode,
        )
        if self._features is not None:
            feats = torch.cat(self._features)
            # Floor at a tenth of the median std: near-constant dimensions stay near-constant.
            floor = 0.1 * float(feats.std(0, unbiased=False).median())
            norm.fields["feature"] = FieldNormalizer.fit(feats, mode="gaussian", min_std=floor)
        return norm

    def subset(self, episode_indices: Sequence[int]) -> DemoDataset:
        """A dataset over some of this one's episodes (shares loaded frames; features follow)."""
        new = object.__new__(DemoDataset)
        new.__dict__.update(self.__getstate__())
        new.episodes = [self.episodes[i] for i in episode_indices]
        new._features = None if self._features is None else [self._features[i] for i in episode_indices]
        new._index = new._build_index()
        return new

    def split(self, val_fraction: float, seed: int = 0) -> tuple[DemoDataset, DemoDataset | None]:
        """Split by episode (never one episode's windows on both sides). ``val_fraction=0`` -> (self, None).

        When every episode carries a stored split (robomimic's ``mask/train`` / ``mask/valid``) and both
        sides are non-empty, that split is used instead of a random one."""
        if not 0.0 <= val_fraction < 1.0:
            raise ConfigError(f"val_fraction must be in [0, 1); found {val_fraction}")
        n = len(self.episodes)
        if val_fraction == 0.0:
            return self, None
        stored = [ep.attrs.get("split") for ep in self.episodes]
        if set(stored) == {"train", "valid"}:
            return (self.subset([i for i, s in enumerate(stored) if s == "train"]),
                    self.subset([i for i, s in enumerate(stored) if s == "valid"]))
        if n < 2:
            raise DataError(
                f"cannot split {n} episode into train and validation; expected at least 2 episodes"
            )
        n_val = min(n - 1, max(1, round(n * val_fraction)))
        order = np.random.default_rng(seed).permutation(n)
        val_idx, train_idx = sorted(order[:n_val].tolist()), sorted(order[n_val:].tolist())
        return self.subset(train_idx), self.subset(val_idx)

    def all_steps(self) -> dict[str, np.ndarray]:
        """Every step of every episode, concatenated (for PE over held-out demonstrations)."""
        return {
            "proprio": np.concatenate([ep.proprio for ep in self.episodes]),
            "actions": np.concatenate([ep.actions for ep in self.episodes]),
        }

    def window_tensors(self) -> dict[str, Any]:
        """Every window stacked into tensors (cached-feature datasets only: images would not fit)."""
        if self._features is None:
            raise DataError(
                "window_tensors() needs attached features (attach_features); image windows are loaded lazily"
            )
        feats, props, acts = [], [], []
        for i in range(len(self)):
            e, steps = self.window(i)
            obs_steps = torch.from_numpy(steps[: self.n_obs_steps])
            feats.append(self._features[e][obs_steps])
            props.append(torch.from_numpy(self.episodes[e].proprio[steps[: self.n_obs_steps]]))
            acts.append(torch.from_numpy(self.episodes[e].actions[steps]))
        return {
            "obs": {"feature": torch.stack(feats), "proprio": torch.stack(props)},
            "action": torch.stack(acts),
        }

    def __repr__(self) -> str:
        return (
            f"DemoDataset({len(self.episodes)} episodes, {len(self)} windows, n_obs_steps={self.n_obs_steps}, "
            f"horizon={self.horizon}, camera={self.camera!r}, image_size={self.image_size})"
        )
