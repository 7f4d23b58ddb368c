"""An objective and a policy head that live outside r900ssl (docs/extending.md).

``python -m r900ssl.<entry> plugins=[my_r900]`` imports this module before anything is built; the
decorators below then put ``my_byol`` into ``r900ssl.objectives.OBJECTIVES`` and ``my_mlp`` into
``r900ssl.policies.POLICIES``, so configs can name them. Their configs are in ``configs/`` next to this
file, added to Hydra's tree with ``hydra.searchpath=[file://configs]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from r900ssl.engine.ema import ema_update
from r900ssl.errors import ConfigError, DataError
from r900ssl.objectives import OBJECTIVES
from r900ssl.objectives.base import Objective, ObjectiveConfig, frozen_copy, paired_parameters
from r900ssl.objectives.losses import cosine_momentum
from r900ssl.policies import POLICIES
from r900ssl.policies.base import Policy
from r900ssl.policies.config import HeadConfig
from r900ssl.policies.frozen import PolicyEncoder


# ---- objective: BYOL (Grill et al., "Bootstrap Your Own Latent", NeurIPS 2020) -------------------
def byol_loss(p: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
    """BYOL Eq. 2, batch mean: ``|| p/||p|| - z/||z|| ||^2 = 2 - 2 <p, z> / (||p|| ||z||)``.

    ``p`` (B, D) the online predictions, ``z`` (B, D) the target projections of the other view (no
    gradient flows into ``z``). A pure function: no module state, no torch.distributed.
    """
    return (2 - 2 * F.cosine_similarity(p, z.detach(), dim=-1)).mean()


def mlp(in_dim: int, hidden_dim: int, out_dim: int) -> nn.Sequential:
    """BYOL's projector / predictor: Linear, BatchNorm, ReLU, Linear (Sec. 3.3)."""
    return nn.Sequential(
        nn.Linear(in_dim, hidden_dim), nn.BatchNorm1d(hidden_dim), nn.ReLU(inplace=True),
        nn.Linear(hidden_dim, out_dim),
    )  # fmt: skip


@dataclass
class MyBYOLConfig(ObjectiveConfig):
    """BYOL's options: defaults, what each is for, and checks."""

    owner = "my_byol"

    momentum: float = 0.99
    """base EMA decay of the target network, raised to 1 by a cosine (BYOL Sec. 3.1)"""
    hidden_dim: int = 4096
    """hidden width of the projector and predictor MLPs"""
    out_dim: int = 256
    """projection size"""

    def __post_init__(self) -> None:
        if not 0.0 <= self.momentum <= 1.0:
            raise ConfigError(f"momentum must be in [0, 1], got {self.momentum}")


@OBJECTIVES.register("my_byol")
class MyBYOL(Objective):
    """BYOL: the online encoder + projector + predictor regresses the EMA target's projection of the
    other view (symmetrised, Eq. 2). It reuses MoCo v3's two-view recipe (``views = "moco_v3"``)."""

    name = "my_byol"
    views = "moco_v3"  # a recipe of r900ssl.data.views.VIEWS: two augmented views of a frame
    num_views = 2
    config_class = MyBYOLConfig

    def __init__(self, encoder: nn.Module, **options):
        cfg = MyBYOLConfig.from_dict(options)  # an unknown option is a one-line error naming the choices
        super().__init__(encoder, cfg)
        self.base_momentum = float(cfg.momentum)
        self.projector = mlp(encoder.feature_dim, cfg.hidden_dim, cfg.out_dim)
        self.predictor = mlp(cfg.out_dim, cfg.hidden_dim, cfg.out_dim)
        self.target_encoder = frozen_copy(self.encoder)
        self.target_projector = frozen_copy(self.projector)

    def training_step(self, batch: dict, step: int) -> dict[str, torch.Tensor]:
        x1, x2 = self.check_views(batch)
        p1, p2 = (self.predictor(self.projector(self.encoder(x))) for x in (x1, x2))
        with torch.no_grad():
            z1, z2 = (self.target_projector(self.target_encoder(x)) for x in (x1, x2))
        loss = byol_loss(p1, z2) + byol_loss(p2, z1)
        return {"loss": loss}

    @torch.no_grad()
    def on_step_end(self, step: int, max_steps: int) -> None:
        """The target follows the online network with BYOL's cosine-scheduled decay (Sec. 3.1)."""
        target, source = paired_parameters(
            [self.encoder, self.projector], [self.target_encoder, self.target_projector]
        )
        ema_update(target, source, cosine_momentum(step + 1, max_steps, self.base_momentum))

    # export_encoder(): the base class's, the online encoder (BYOL releases the online network).


# ---- policy head: a deterministic MLP on the (frozen) encoder's feature and the proprio ------------
@dataclass
class MyMLPConfig(HeadConfig):
    """The head's options: defaults, what each is for, and checks (``encoder``, ``action_dim`` and
    ``proprio_dim`` come from HeadConfig; train_policy sets the widths from the data)."""

    owner = "my_mlp"

    hidden_dim: int = 256
    """hidden units of the MLP"""
    normalizer_mode: str = "minmax"
    """action and proprio normalisation fitted on the training set: minmax | gaussian | identity"""

    def __post_init__(self) -> None:
        super().__post_init__()
        if int(self.hidden_dim) < 1:
            raise ConfigError(f"hidden_dim={self.hidden_dim!r}: expected a positive integer")


@POLICIES.register("my_mlp")
class MyMLPPolicy(Policy):
    """Regresses the normalised action from the current frame's feature and proprio (mean squared error)."""

    name = "my_mlp"
    config_class = MyMLPConfig
    n_obs_steps = 1  # observation steps the head sees
    n_action_steps = 1  # actions it predicts per call; horizon = n_obs_steps - 1 + n_action_steps

    def __init__(self, **options: Any):
        cfg = MyMLPConfig.from_dict(options)  # an unknown option is a one-line error naming the choices
        enc = PolicyEncoder(cfg.encoder)
        cfg.encoder = enc.spec
        super().__init__(cfg.to_dict())  # the checkpoint stores these values: load_policy rebuilds the head
        self.encoder = enc
        self.head = nn.Sequential(
            nn.Linear(enc.feature_dim + cfg.proprio_dim, cfg.hidden_dim), nn.ReLU(), nn.Linear(cfg.hidden_dim, cfg.action_dim)
        )

    @property
    def supports_cached_features(self) -> bool:
        """A frozen encoder's features are computed once and arrive as ``obs["feature"]``."""
        return self.encoder.frozen

    def normalized_action(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """(B, 5) action in normalised units from a batch of observations (cached features or frames)."""
        device = self.head[0].weight.device
        if "feature" in obs:
            feat = obs["feature"][:, -1].to(device, torch.float32)
        elif "top_rgb" in obs:
            feat = self.encoder.encode_uint8(obs["top_rgb"][:, -1])
        else:
            raise DataError(f"observation lacks 'top_rgb' (or cached 'feature'); found keys {sorted(obs)}")
        prop = torch.as_tensor(obs["proprio"])[:, -1].to(device, torch.float32)
        return self.head(torch.cat([feat, self.normalizer["proprio"].normalize(prop)], dim=-1))

    def training_step(self, batch: dict[str, Any], step: int) -> dict[str, torch.Tensor]:
        action = batch["action"][:, 0].to(self.head[0].weight.device, torch.float32)
        loss = F.mse_loss(self.normalized_action(batch["obs"]), self.normalizer["action"].normalize(action))
        return {"loss": loss}

    @torch.no_grad()
    def predict_action_batch(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        return self.normalizer["action"].unnormalize(self.normalized_action(obs)).unsqueeze(1)

    def predict_action(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        self.check_obs(obs)
        batch = {"top_rgb": torch.as_tensor(np.ascontiguousarray(obs["top_rgb"]))[None],
                 "proprio": torch.as_tensor(np.asarray(obs["proprio"], np.float32))[None]}  # fmt: skip
        return self.predict_action_batch(batch)[0].cpu().numpy().astype(np.float32)

    def saliency_target(self, obs: dict[str, np.ndarray], component: int | None, **kw: Any):
        """FullGrad explains the normalised action (component ``component``, or its L2 norm) as a
        function of the current frame's pixels, through this head's own forward pass."""
        from r900ssl.policies.saliency_target import SaliencySetup, Select, resize_to

        self.check_obs(obs)
        frame = obs["top_rgb"][-1]
        pixels = self.encoder.preprocess(torch.as_tensor(np.ascontiguousarray(frame))[None])
        proprio = torch.as_tensor(np.asarray(obs["proprio"][-1], np.float32))[None].to(pixels.device)

        def action(px: torch.Tensor) -> torch.Tensor:
            feats = self.encoder(px)[:, None]
            prop = proprio[:, None].expand(feats.shape[0], -1, -1)
            return self.normalized_action({"feature": feats, "proprio": prop})

        return SaliencySetup(
            model=Select(action, component),
            pixels=pixels,
            layers_from=self.encoder.encoder,
            num_prefix_tokens=int(getattr(self.encoder.encoder.backbone, "num_prefix_tokens", 0)),
            to_frame=resize_to(frame.shape[:2]),
            describe="my_mlp action, normalised units",
        )
