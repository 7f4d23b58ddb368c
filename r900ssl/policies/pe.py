"""PE on held-out demonstrations: predict each step's action and compare with the demonstrated one.

PE, the prediction error, is "the mean absolute difference between predicted actions and ground truth"
(R900 Sec. IV-C). Here in env units: metres for x, y, z, radians for yaw and the gripper opening (1 open,
0 closed), averaged over every step and all five dimensions; per-dimension values too. The paper does not
state its units; :func:`prediction_error` also reports PE in the policy's normalised units (each
dimension's training range mapped to [-1, 1]) when given the normaliser. Training validates a policy
with it, and ``r900ssl.evaluate`` reports it.

For a policy with ``n_obs_steps = o`` and ``n_action_steps = a`` every step ``t`` of every held-out
episode is the current observation once (history ``t-o+1 .. t``, edge-padded); the ``a`` predicted
actions are compared with the demonstrated actions ``t .. t+a-1`` (the last one repeated past the end,
as the training windows are padded). BC-GMM: ``o = a = 1``, one prediction per step.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch.utils.data import DataLoader
from tqdm.auto import tqdm

from r900ssl.errors import R900Error
from r900ssl.policies.dataset import DemoDataset
from r900ssl.spec import ACTION_DIM, ACTION_NAMES


def prediction_error(predicted: np.ndarray, target: np.ndarray, scale: np.ndarray | None = None) -> dict:
    """PE = mean |predicted - target| over all rows and the 5 action dimensions (env units).

    Returns ``{"pe": float, "per_dim": {"x": .., "y": .., "z": .., "yaw": .., "gripper": ..}, "n": rows}``
    and, when ``scale`` (the normaliser's per-dimension scale, env -> normalised) is given, ``"pe_normalized"``.
    2-D arrays of another width (another robot's actions) name their dimensions ``a0``, ``a1``, ...
    """
    width = np.shape(target)[-1] if np.ndim(target) == 2 else ACTION_DIM
    predicted = np.asarray(predicted, dtype=np.float64).reshape(-1, width)
    target = np.asarray(target, dtype=np.float64).reshape(-1, width)
    names = ACTION_NAMES if width == ACTION_DIM else tuple(f"a{i}" for i in range(width))
    if predicted.shape != target.shape or predicted.shape[0] == 0:
        raise R900Error(f"PE needs equal, non-empty (n, {width}) arrays; found {predicted.shape} and {target.shape}")
    err = np.abs(predicted - target)
    out = {
        "pe": float(err.mean()),
        "per_dim": {name: float(v) for name, v in zip(names, err.mean(0))},
        "n": int(err.shape[0]),
        "units": "env units: metres (x, y, z), radians (yaw), opening 0..1 (gripper)"
        if width == ACTION_DIM else "the dataset's action units",
    }
    if scale is not None:
        out["pe_normalized"] = float((err * np.asarray(scale, dtype=np.float64).reshape(1, -1)).mean())
    return out


def pe_dataset(policy, episodes, camera: str = "top", image_size: int | None = None, fmt: str = "auto",
               keys: dict | None = None) -> DemoDataset:
    """Windows aligned so that window ``i``'s actions ``[o-1:]`` are what the policy predicts (``fmt`` and
    ``keys``: LeRobot / robomimic sources, see ``DemoDataset``)."""
    o, a = int(policy.n_obs_steps), int(policy.n_action_steps)
    return DemoDataset(episodes, n_obs_steps=o, horizon=o - 1 + a, camera=camera, image_size=image_size,
                       pad_after=a - 1, fmt=fmt, keys=keys)


def _has_batched(policy) -> bool:
    from r900ssl.policies.base import Policy

    return type(policy).predict_action_batch is not Policy.predict_action_batch


@torch.no_grad()
def evaluate_pe(policy, dataset: DemoDataset, batch_size: int = 256, seed: int = 0) -> dict[str, Any]:
    """PE (env units, per dimension, and normalised) of ``policy`` over every window of ``dataset``."""
    policy.eval()
    policy.reset(seed=seed)
    o = int(policy.n_obs_steps)
    preds, targets = [], []
    loader = DataLoader(dataset, batch_size=batch_size, shuffle=False, num_workers=0)
    for batch in tqdm(loader, desc="PE", unit="batch", disable=None):
        target = batch["action"][
            :, o - 1 : o - 1 + int(policy.n_action_steps)
        ]  # longer windows: the executed part
        if _has_batched(policy):
            pred = policy.predict_action_batch(batch["obs"]).cpu()
        else:  # one observation at a time through the public interface
            rows = []
            for i in range(target.shape[0]):
                policy.reset(seed=seed)
                rows.append(
                    torch.as_tensor(policy.predict_action({k: v[i].numpy() for k, v in batch["obs"].items()}))
                )
            pred = torch.stack(rows)
        preds.append(pred.reshape(-1, target.shape[-1]).numpy())
        targets.append(target.reshape(-1, target.shape[-1]).numpy())
    scale = policy.normalizer["action"].scale.detach().cpu().numpy()
    return prediction_error(np.concatenate(preds), np.concatenate(targets), scale=scale)
