"""Explain the frames of one recorded episode with FullGrad and measure the task-area share.

Used by ``python -m r900ssl.saliency`` (see docs/saliency.md); callable from Python too.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from tqdm import tqdm

from r900ssl.errors import ConfigError, DataError
from r900ssl.eval.saliency.fullgrad import FullGrad, area_fraction, task_area_share
from r900ssl.eval.saliency.render import grid, overlay, write_mp4, write_png
from r900ssl.eval.saliency.replay import replay_masks
from r900ssl.io import atomic_write_json, to_plain
from r900ssl.policies.saliency_target import component_indices, encoder_setup


def load_model(policy_path: str | None, encoder: str | None, device: str):
    """A policy from its checkpoint, or a bare encoder (registry name or exported file)."""
    if bool(policy_path) == bool(encoder):
        raise ConfigError(
            "give exactly one of policy_path (a policy checkpoint) or encoder_only (an encoder name or file)"
        )
    if policy_path:
        from r900ssl.policies.base import load_policy

        return load_policy(policy_path, map_location=device), None
    from r900ssl.encoders import ENCODERS, build_encoder, load_encoder

    enc = build_encoder(encoder) if encoder in ENCODERS else load_encoder(encoder)
    return None, enc.to(device).eval()


def read_episode(demos: str | os.PathLike, episode: int | str, camera: str):
    """``(name, frames, proprio, actions, attrs)`` of one episode, picked by index or by name."""
    from r900ssl.data.episodes import EpisodeReader
    from r900ssl.policies.dataset import read_demo_episodes

    demos_list = read_demo_episodes(demos)
    if isinstance(episode, int) or (isinstance(episode, str) and episode.isdigit()):
        i = int(episode)
        if not 0 <= i < len(demos_list):
            raise ConfigError(
                f"episode index {i} out of range; the set has {len(demos_list)} episodes (0..{len(demos_list) - 1})"
            )
        demo = demos_list[i]
    else:
        match = [d for d in demos_list if d.name == episode]
        if not match:
            raise ConfigError(
                f"unknown episode {episode!r}; choices include {', '.join(d.name for d in demos_list[:5])}"
            )
        demo = match[0]
    field_name = f"{camera}_rgb"
    frames = getattr(EpisodeReader(demo.path).load(demo.name, fields=(field_name,)), field_name)
    if frames is None:
        raise DataError(f"episode {demo.name!r} in {demo.path!r} has no {field_name} frames")
    return demo.name, np.asarray(frames), demo.proprio, demo.actions, demo.attrs


def pick_steps(n: int, frames: int | None, steps: list[int] | None) -> list[int]:
    if steps:
        bad = [s for s in steps if not 0 <= int(s) < n]
        if bad:
            raise ConfigError(f"steps {bad} out of range for an episode of {n} steps (0..{n - 1})")
        return [int(s) for s in steps]
    if frames is None or int(frames) < 1:
        raise ConfigError(f"frames must be a positive integer, got {frames!r}")
    return sorted(set(np.linspace(0, n - 1, min(int(frames), n)).round().astype(int).tolist()))


def _resize_mask(mask: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    if mask.shape == shape:
        return mask
    return cv2.resize(mask.astype(np.uint8), (shape[1], shape[0]), interpolation=cv2.INTER_NEAREST).astype(
        bool
    )


class Explainer:
    """FullGrad maps for one policy (or encoder) on observation histories of an episode."""

    def __init__(
        self,
        policy,
        encoder,
        component: str | int = "all",
        postprocess: str = "fullgrad",
        ddim_steps: int = 10,
        seed: int = 0,
    ):
        self.policy, self.encoder = policy, encoder
        self.indices = component_indices(component) if policy is not None else [None]
        self.postprocess, self.ddim_steps, self.seed = postprocess, ddim_steps, seed
        self.n_obs_steps = policy.n_obs_steps if policy is not None else 1
        # Diffusion Policy sees frames at its own image_size (the dataset resizes them likewise).
        self.input_size = (
            policy.config.get("image_size") if policy is not None and policy.name == "diffusion" else None
        )
        self.describe = ""
        self.num_layers = 0

    def model_frames(self, frames: np.ndarray) -> np.ndarray:
        """The frames as the model sees them (Diffusion Policy resizes to its ``image_size`` first)."""
        if self.input_size is None:
            return frames
        return self.policy.frames_at_input_size(torch.as_tensor(frames)[None])[0].numpy()

    def explain(self, frames: np.ndarray, proprio: np.ndarray, t: int) -> np.ndarray:
        """Saliency map (H, W) in [0, 1] over ``frames[t]`` (frames at the policy's input size)."""
        hist = np.clip(np.arange(t - self.n_obs_steps + 1, t + 1), 0, len(frames) - 1)
        obs = {"top_rgb": frames[hist], "proprio": proprio[hist]}
        maps = []
        for index in self.indices:
            if self.policy is not None:
                setup = self.policy.saliency_target(obs, index, ddim_steps=self.ddim_steps, seed=self.seed)
            else:
                setup = encoder_setup(self.encoder, frames[t])
            self.describe = setup.describe
            fg = FullGrad(
                setup.model,
                layers_from=setup.layers_from,
                num_prefix_tokens=setup.num_prefix_tokens,
            )
            self.num_layers = len(fg.layers)
            maps.append(fg(setup.pixels, postprocess=self.postprocess))
        m = torch.stack(maps).mean(0)
        m = setup.to_frame(m)[0]
        m = m - m.min()
        return (m / (m.max() + 1e-7)).detach().cpu().numpy()


def run_saliency(cfg: dict[str, Any]) -> dict[str, Any]:
    """Write the PNG grid (and optional mp4) and ``saliency.json``; return the JSON's content."""
    device = cfg.get("device", "cpu")
    policy, encoder = load_model(cfg.get("policy_path"), cfg.get("encoder_only"), device)
    name, frames, proprio, actions, attrs = read_episode(
        cfg["demos"], cfg.get("episode", 0), cfg.get("camera", "top")
    )
    steps = pick_steps(len(frames), cfg.get("frames"), cfg.get("steps"))
    explainer = Explainer(
        policy,
        encoder,
        cfg.get("component", "all"),
        cfg.get("postprocess", "fullgrad"),
        int(cfg.get("ddim_steps", 10)),
        int(cfg.get("seed", 0)),
    )
    video_steps = (
        list(range(0, len(frames), max(1, int(cfg.get("video_stride", 1))))) if cfg.get("video") else []
    )

    replay = None
    if cfg.get("task_area", True):
        replay = replay_masks(
            attrs,
            actions,
            frames,
            sorted(set(steps) | set(video_steps)),
            cfg.get("camera", "top"),
            float(cfg.get("replay_tolerance", 3.0)),
        )
    inputs = explainer.model_frames(frames)
    records, grid_frames, grid_maps, grid_masks, labels = [], [], [], [], []
    for t in tqdm(steps, desc="saliency", disable=None):
        sal = explainer.explain(inputs, proprio, t)
        frame = inputs[t]
        mask = replay.masks.get(t) if replay is not None else None
        mask = _resize_mask(mask, sal.shape) if mask is not None else None
        rec = {"step": int(t)}
        if mask is not None:
            rec["task_area_share"] = task_area_share(sal, mask)
            rec["area_fraction"] = area_fraction(mask)
        records.append(rec)
        grid_frames.append(frame)
        grid_maps.append(sal)
        grid_masks.append(mask)
        labels.append(f"t={t}" + (f" share={rec['task_area_share']:.2f}" if mask is not None else ""))

    output = Path(cfg.get("output", "saliency.png"))
    write_png(output, grid(grid_frames, grid_maps, grid_masks, labels, alpha=float(cfg.get("alpha", 0.5))))
    shares = [
        r["task_area_share"] for r in records if "task_area_share" in r and np.isfinite(r["task_area_share"])
    ]
    areas = [r["area_fraction"] for r in records if "area_fraction" in r]
    result: dict[str, Any] = {
        "grid": output.name,
        "episode": name,
        "explained": explainer.describe,
        "component": cfg.get("component", "all") if policy is not None else "norm",
        "postprocess": cfg.get("postprocess", "fullgrad"),
        "bias_layers": explainer.num_layers,
        "task_area_share": float(np.mean(shares)) if shares else None,
        "area_fraction": float(np.mean(areas)) if areas else None,
        "share_over_area": float(np.mean(shares) / np.mean(areas)) if shares and np.mean(areas) > 0 else None,
        "frames": records,
    }
    if replay is not None:
        result["replay"] = {"max_frame_diff": replay.max_frame_diff, "reason": replay.reason}
    if video_steps:
        video = []
        for t in tqdm(video_steps, desc="saliency video", disable=None):
            video.append(
                overlay(inputs[t], explainer.explain(inputs, proprio, t), float(cfg.get("alpha", 0.5)))
            )
        result["video"] = write_mp4(output.with_suffix(".mp4"), video, int(cfg.get("fps", 10))).name
    atomic_write_json(output.parent / "saliency.json", to_plain(result), sort_keys=False)
    return result
