"""BC-GMM: behaviour cloning with a Gaussian-mixture action head on a (frozen) image encoder.

R900 Sec. IV-B/IV-C: "behavior cloning with Gaussian mixtures ... five kernels, a learning rate of 1e-4,
L2 weight decay of 1e-4 and 50,000 iterations", following robomimic's BC-GMM (Mandlekar et al. 2021):

- input: the encoder's feature of the current top frame, concatenated with the normalised 5-D proprio;
  with ``feature_norm`` (off by default, as robomimic) frozen features are first standardised per dimension with statistics
  fitted on the training set (a fixed affine map, like the affine-free BatchNorm of MAE's linear probe:
  differences between frames in a random or pre-trained feature space are often tiny next to its offsets);
- an MLP (ReLU) to ``num_modes`` mixture logits, means and raw scales over the normalised 5-D action;
  scales are ``softplus(raw) + min_std`` (min_std 1e-4); means are squashed, ``tanh(raw)``, into (-1, 1),
  the min-max normalised action range, as robomimic's ``GMMActorNetwork.forward_train`` does when
  ``use_tanh=False`` (BC-GMM's default: no tanh-wrapped *distribution*, so the means themselves are
  squashed); ``mean_activation="none"`` leaves them unbounded;
- loss: mean negative log-likelihood of the demonstrated action (:mod:`r900ssl.policies.gmm`);
  ``proprio_noise`` (env units, beyond the paper) adds Gaussian noise to the proprio while training, as
  robomimic's ``GaussianNoiseRandomizer`` does to low-dimensional observations: the head then maps a
  neighbourhood of every demonstrated state to its demonstrated action (with ``action_frame=relative``,
  to the move from the disturbed state), so a rollout that drifts a millimetre off the demonstrations
  is pulled back instead of meeting an input it was never trained on;
- evaluation (``low_noise_eval``, robomimic's default): every component's std is set to 1e-4, then
  ``eval_sampling="sample"`` (default, robomimic) draws a component from the mixture weights and takes
  its mean plus 1e-4 noise; ``eval_sampling="mode"`` returns the mean of the most probable component
  (deterministic). ``low_noise_eval=false`` samples from the fitted mixture as trained.

``n_obs_steps = n_action_steps = 1``: one observation in, one target action out (10 Hz).

``action_frame`` (beyond the paper): ``absolute`` (default, robomimic and R900) models the commanded
target itself; ``relative`` models, on ``relative_dims`` (default x, y, z, yaw), the move from the
current proprio to the target, and adds the proprio back at inference. The simulator's controller
reaches a target within one step, so an absolute target is "the current pose plus a few millimetres":
a regression of it from a weak image feature shrinks toward the demonstrations' mean position, while
the move itself is what the image has to supply.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import nn

from r900ssl.engine.ema import ema_decay, ema_update_module
from r900ssl.errors import ConfigError, DataError
from r900ssl.policies import POLICIES
from r900ssl.policies.base import Policy
from r900ssl.policies.config import HeadConfig, register_schema
from r900ssl.policies.frozen import PolicyEncoder
from r900ssl.policies.gmm import MIN_STD, gmm_mode, gmm_nll, gmm_sample, gmm_scales
from r900ssl.policies.readout import TRAINED_READOUTS, build_readout, check_readout
from r900ssl.spec import ACTION_DIM

EVAL_SAMPLING = ("sample", "mode")
ACTION_FRAMES = ("absolute", "relative")
MEAN_ACTIVATIONS = ("tanh", "none")


class GMMHead(nn.Module):
    """MLP from an input vector to a ``num_modes``-component diagonal Gaussian mixture over ``action_dim``."""

    def __init__(self, in_dim: int, hidden_dims: list[int], num_modes: int, action_dim: int = ACTION_DIM):
        super().__init__()
        layers: list[nn.Module] = []
        last = in_dim
        for h in hidden_dims:
            layers += [nn.Linear(last, h), nn.ReLU()]
            last = h
        self.trunk = nn.Sequential(*layers)
        self.num_modes, self.action_dim = num_modes, action_dim
        self.mean = nn.Linear(last, num_modes * action_dim)
        self.scale = nn.Linear(last, num_modes * action_dim)
        self.logits = nn.Linear(last, num_modes)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """-> means (B, K, D), raw scales (B, K, D), logits (B, K)."""
        h = self.trunk(x)
        shape = (x.shape[0], self.num_modes, self.action_dim)
        return self.mean(h).view(shape), self.scale(h).view(shape), self.logits(h)


@dataclass
class BCGMMConfig(HeadConfig):
    """BC-GMM's options (``r900ssl/configs/policy/bc_gmm.yaml`` holds the paper's values)."""

    owner = "bc_gmm"

    num_modes: int = 5
    """mixture components (R900: "five kernels")"""
    hidden_dims: list[int] = field(default_factory=lambda: [1024, 1024])
    """MLP widths of the head (robomimic's actor_layer_dims)"""
    min_std: float = MIN_STD
    """added to the softplus scales (robomimic's min_std)"""
    low_noise_eval: bool = True
    """at evaluation every std becomes min_std (robomimic's low_noise_eval)"""
    eval_sampling: str = "sample"
    """sample: a component drawn by its weight, its mean (+1e-4 noise), as robomimic | mode: the mean of the
    most probable component (deterministic)"""
    feature_dim: int | None = None
    """the encoder's feature size, to catch a wrong encoder; None takes the encoder's"""
    normalizer_mode: str = "minmax"
    """action and proprio normalisation fitted on the training set: minmax ([-1, 1]) | gaussian | identity"""
    use_proprio: bool = True
    """concatenate the normalised proprio to the image feature (R900: visual and proprioceptive input)"""
    feature_norm: bool = False
    """standardise frozen features per dimension with statistics of the training set's cached features"""
    n_obs_steps: int = 1
    """observation steps: BC-GMM sees the current step only"""
    n_action_steps: int = 1
    """actions executed per prediction: BC-GMM predicts one"""
    mean_activation: str = "tanh"
    """tanh: component means squashed into (-1, 1) as robomimic's GMMActorNetwork does with use_tanh=false |
    none: unbounded"""
    readout: str = "pooled"
    """how the head reads the frozen encoder: pooled (R900: the encoder's vector) | keypoints | spatial_softmax |
    attention (the last three beyond the paper; docs/policies.md)"""
    num_kp: int = 32
    """keypoints of readout=spatial_softmax"""
    attn_dim: int = 64
    """readout=attention: channels the tokens are projected to, and the pooled vector's size"""
    attn_heads: int = 4
    """readout=attention: attention heads (attn_dim must be a multiple)"""
    action_frame: str = "absolute"
    """absolute: the commanded target (R900, robomimic) | relative: on relative_dims, the move from the
    current proprio to the target (beyond the paper)"""
    relative_dims: list[int] = field(default_factory=lambda: [0, 1, 2, 3])
    """action dimensions read relative to the proprio with action_frame=relative (x, y, z, yaw)"""
    use_ema: bool = False
    """act with a power-law EMA of the trained readout and head (Diffusion Policy's EMAModel; beyond the paper)"""
    ema_power: float = 0.75
    """EMA power: decay = 1 - (1 + n) ** -power, capped at 0.9999"""
    proprio_noise: float | list[float] = 0.0
    """std of Gaussian noise added to the proprio while training, env units: one number, or one per proprio
    dimension (robomimic's GaussianNoiseRandomizer; beyond the paper)"""

    def __post_init__(self) -> None:
        super().__post_init__()
        if (int(self.n_obs_steps), int(self.n_action_steps)) != (1, 1):
            raise ConfigError(
                f"BC-GMM observes 1 step and predicts 1 action; found n_obs_steps={self.n_obs_steps}, "
                f"n_action_steps={self.n_action_steps} (use policy=diffusion for histories and chunks)"
            )
        for name, value, choices in (("eval_sampling", self.eval_sampling, EVAL_SAMPLING),
                                     ("mean_activation", self.mean_activation, MEAN_ACTIVATIONS),
                                     ("action_frame", self.action_frame, ACTION_FRAMES)):  # fmt: skip
            if value not in choices:
                raise ConfigError(f"unknown {name} {value!r}; choices: {', '.join(choices)}")
        self.readout = check_readout(self.readout)
        self.relative_dims = sorted({int(d) for d in self.relative_dims})
        shared = min(int(self.action_dim), int(self.proprio_dim))
        if self.action_frame == "relative" and (
            not self.relative_dims or self.relative_dims[0] < 0 or self.relative_dims[-1] >= shared
        ):
            raise ConfigError(
                f"relative_dims {self.relative_dims} must be action dimensions that the proprio shares: 0..{shared - 1}"
            )
        if int(self.num_modes) < 1:
            raise ConfigError(f"num_modes must be >= 1; found {self.num_modes}")
        if self.use_ema and not 0.0 < float(self.ema_power) <= 1.0:
            raise ConfigError(f"ema_power={self.ema_power!r}, expected a number in (0, 1]")
        noise = self.proprio_noise
        noise = [float(noise)] * int(self.proprio_dim) if np.isscalar(noise) else [float(v) for v in noise]
        if not any(noise):  # no noise: whatever the width given, one zero per proprio dimension of the data
            noise = [0.0] * int(self.proprio_dim)
        if len(noise) != int(self.proprio_dim) or min(noise) < 0:
            raise ConfigError(
                f"proprio_noise {self.proprio_noise!r}: expected one std >= 0 or {int(self.proprio_dim)} of them (env units)"
            )
        self.proprio_noise = noise
        self.hidden_dims = [int(h) for h in self.hidden_dims]


@POLICIES.register("bc_gmm")
class BCGMMPolicy(Policy):
    """BC-GMM on an encoder (see the module docstring). Build with ``build_policy("bc_gmm", encoder={...},
    **options)``; the options are :class:`BCGMMConfig`'s."""

    name = "bc_gmm"
    config_class = BCGMMConfig
    n_obs_steps = 1
    n_action_steps = 1

    def __init__(self, **options: Any):
        cfg = BCGMMConfig.from_dict(options)
        readout = cfg.readout
        output = "grid" if readout in TRAINED_READOUTS else readout
        self_encoder = PolicyEncoder(cfg.encoder, output=output)
        if cfg.feature_dim is not None and int(cfg.feature_dim) != self_encoder.feature_dim:
            raise ConfigError(
                f"encoder {self_encoder.spec['name']!r} gives {self_encoder.feature_dim}-d features; "
                f"the head expects feature_dim={cfg.feature_dim}"
            )
        cfg.encoder, cfg.feature_dim = self_encoder.spec, self_encoder.feature_dim
        config = cfg.to_dict()
        for key in ("n_obs_steps", "n_action_steps"):  # fixed for BC-GMM: not part of what rebuilds it
            config.pop(key)
        super().__init__(config)
        self.cfg = cfg
        self.encoder = self_encoder
        self.feature_dim = self_encoder.feature_dim
        self.image_size = self_encoder.image_size
        self.min_std = float(cfg.min_std)
        self.low_noise_eval = bool(cfg.low_noise_eval)
        self.eval_sampling = cfg.eval_sampling
        self.use_proprio = bool(cfg.use_proprio)
        self.feature_norm = bool(cfg.feature_norm)
        self.mean_activation = cfg.mean_activation
        self.readout_name = readout
        # spatial_softmax, attention: a trained layer between the frozen token grid and the MLP.
        self.readout = build_readout(readout, self_encoder.channels, cfg.num_kp, cfg.attn_dim, cfg.attn_heads)
        head_in = self.readout.out_dim if readout in TRAINED_READOUTS else self.feature_dim
        # Standardised frozen features (fitted with the cached features; identity until fitted).
        self.normalizer.add_field("feature", head_in, "gaussian")
        if readout in TRAINED_READOUTS and self.feature_norm:
            # Each token channel standardised over frames and positions (statistics from the cached grid):
            # a random encoder's tokens differ little between positions next to their channel offsets,
            # and the keypoint projection sees the differences only once the offsets are gone.
            self.normalizer.add_field("token", self_encoder.channels, "gaussian")
        in_dim = head_in + (self.proprio_dim if self.use_proprio else 0)
        self.head = GMMHead(in_dim, cfg.hidden_dims, cfg.num_modes, action_dim=self.action_dim)
        self.action_frame = cfg.action_frame
        self.relative_dims = cfg.relative_dims
        if self.action_frame == "relative":
            # What the mixture models: the action with relative_dims replaced by (action - proprio),
            # min-max scaled per dimension like the action (statistics from the training set).
            self.normalizer.add_field("target", self.action_dim, cfg.normalizer_mode)
        self.use_ema = bool(cfg.use_ema)
        self.ema_power = float(cfg.ema_power)
        if self.use_ema:
            # Power-law EMA of the trained readout and head (Diffusion Policy's EMAModel), used at inference;
            # a sub-module so the checkpoint holds it.
            self.ema = nn.ModuleDict({"readout": copy.deepcopy(self.readout), "head": copy.deepcopy(self.head)})
            self.ema.requires_grad_(False)
            self.register_buffer("ema_updates", torch.zeros((), dtype=torch.long))
        self.register_buffer("proprio_noise", torch.tensor(cfg.proprio_noise), persistent=False)
        self._generator = torch.Generator().manual_seed(0)

    def set_normalizer(self, normalizer) -> None:
        """As :meth:`Policy.set_normalizer`; with a trained readout (``spatial_softmax``, ``attention``) the
        cached features are the token grid, not what the head reads (keypoints in [-1, 1], or the attention
        pool's output), so the ``feature`` statistics are not loaded as such: with ``feature_norm`` they give
        each token channel's mean and std over frames and positions, which standardise the grid before the
        readout; the readout's output is left as it is."""
        fields = [f for f in self.normalizer.fields if not (f == "feature" and self.readout_name in TRAINED_READOUTS)]
        self.normalizer.load_from(normalizer, fields=[f for f in fields if f in normalizer.fields])
        if "token" in self.normalizer.fields and "feature" in normalizer.fields:
            self._fit_token_statistics(normalizer["feature"])
        if self.action_frame == "relative":
            if "action_relative" not in normalizer.fields:
                raise DataError("action_frame=relative needs the dataset's 'action_relative' statistics "
                                "(DemoDataset.get_normalizer); found fields " + ", ".join(normalizer.fields))
            target = self.normalizer["target"]
            dims = torch.tensor(self.relative_dims)
            for name in ("offset", "scale"):
                values = getattr(normalizer["action"], name).clone()
                values[dims] = getattr(normalizer["action_relative"], name)[dims]
                getattr(target, name).copy_(values)
            target.fitted.fill_(True)

    def load_weights(self, state_dict: dict[str, torch.Tensor], source: str = "checkpoint") -> None:
        """As :meth:`Policy.load_weights`; a spatial-softmax checkpoint saved before the per-channel token
        statistics existed was trained on the raw grid, which the unfitted (identity) statistics reproduce."""
        token = "normalizer.fields.token."
        own = self.state_dict()
        if token + "offset" in own and token + "offset" not in state_dict:
            state_dict = {**state_dict, token + "fitted": torch.zeros((), dtype=torch.bool),
                          token + "offset": torch.zeros_like(own[token + "offset"]),
                          token + "scale": torch.ones_like(own[token + "scale"])}
        super().load_weights(state_dict, source)

    def _fit_token_statistics(self, grid_field) -> None:
        """Per-channel mean and std over frames and positions, from the per-dimension statistics of the
        flattened ``(positions x channels)`` grid: mean of the means, and E[x^2] - mean^2."""
        channels = self.encoder.channels
        if grid_field.dim % channels:
            raise DataError(f"a grid of {grid_field.dim} numbers is not a multiple of {channels} channels")
        mean = grid_field.offset.view(-1, channels)
        std = 1.0 / grid_field.scale.view(-1, channels)
        channel_mean = mean.mean(0)
        channel_var = (std**2 + mean**2).mean(0) - channel_mean**2
        token = self.normalizer["token"]
        token.offset.copy_(channel_mean)
        token.scale.copy_(channel_var.clamp_min(1e-12).rsqrt())
        token.fitted.fill_(True)

    def _target_field(self):
        return self.normalizer["target" if self.action_frame == "relative" else "action"]

    def action_to_target(self, action: torch.Tensor, proprio: torch.Tensor) -> torch.Tensor:
        """Env-unit actions (B, A) -> what the mixture models, in env units (the action itself, or on
        ``relative_dims`` the move from ``proprio`` (B, P))."""
        if self.action_frame == "absolute":
            return action
        target = action.clone()
        target[:, self.relative_dims] -= proprio[:, self.relative_dims].to(action)
        return target

    def target_to_action(self, target: torch.Tensor, proprio: torch.Tensor) -> torch.Tensor:
        """Inverse of :meth:`action_to_target`."""
        if self.action_frame == "absolute":
            return target
        action = target.clone()
        action[:, self.relative_dims] += proprio[:, self.relative_dims].to(target)
        return action

    @property
    def supports_cached_features(self) -> bool:
        """A frozen encoder's features can be computed once (``features.py``) and fed as ``obs["feature"]``."""
        return self.encoder.frozen

    # --- forward --------------------------------------------------------------------------------
    def features(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """(B, feature_dim) for the current step: cached ``feature`` or encoded ``top_rgb`` frames."""
        if "feature" in obs:
            feat = obs["feature"][:, -1].to(self.head.mean.weight.device, torch.float32)
            if feat.shape[-1] != self.feature_dim:
                raise DataError(
                    f"cached features have size {feat.shape[-1]}; the head expects feature_dim={self.feature_dim} "
                    f"(encoder {self.encoder.spec['name']!r})"
                )
            return feat
        if "top_rgb" not in obs:
            raise DataError(f"observation lacks 'top_rgb' (or cached 'feature'); found keys {sorted(obs)}")
        return self.encoder.encode_uint8(obs["top_rgb"][:, -1])

    def mixture(
        self, obs: dict[str, torch.Tensor], inference: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Mixture parameters in normalised action units: means, stds (B, K, 5), logits (B, K).
        ``inference``: through the EMA readout and head when ``use_ema`` (as a rollout acts)."""
        readout, head = (self.ema["readout"], self.ema["head"]) if inference and self.use_ema else (self.readout, self.head)
        feat = self.features(obs)
        if "token" in self.normalizer.fields:
            feat = self.normalizer["token"].normalize(feat.view(feat.shape[0], -1, self.encoder.channels)).flatten(1)
        x = readout(feat)
        if self.feature_norm and self.readout_name not in TRAINED_READOUTS:
            x = self.normalizer["feature"].normalize(x)
        if self.use_proprio:
            prop = torch.as_tensor(obs["proprio"])[:, -1].to(x.device, torch.float32)
            x = torch.cat([x, self.normalizer["proprio"].normalize(prop)], dim=-1)
        means, raw, logits = head(x)
        if self.mean_activation == "tanh":
            means = torch.tanh(means)  # robomimic: means in (-1, 1), the normalised action range
        return means, gmm_scales(raw, self.min_std), logits

    def training_step(self, batch: dict[str, Any], step: int) -> dict[str, torch.Tensor]:
        """NLL of the demonstrated action; also logs PE (env units) of the low-noise mode."""
        action = batch["action"][:, 0].to(self.head.mean.weight.device, torch.float32)
        if action.shape[-1] != self.action_dim:
            raise DataError(f"actions have size {action.shape[-1]}; expected {self.action_dim}")
        obs = batch["obs"]
        if self.training and bool(self.proprio_noise.any()):
            history = torch.as_tensor(obs["proprio"]).to(action)
            obs = {**obs, "proprio": history + torch.randn_like(history) * self.proprio_noise}
        proprio = torch.as_tensor(obs["proprio"])[:, -1].to(action)
        means, stds, logits = self.mixture(obs)
        field = self._target_field()
        nll = gmm_nll(means, stds, logits, field.normalize(self.action_to_target(action, proprio))).mean()
        with torch.no_grad():
            pred = self.target_to_action(field.unnormalize(gmm_mode(means, logits)), proprio)
            pe = (pred - action).abs().mean()
        return {"loss": nll, "nll": nll.detach(), "pe": pe}

    def param_groups(self, weight_decay: float) -> list[dict]:
        """L2 weight decay on every trainable parameter, as robomimic's Adam(weight_decay=l2)."""
        return [{"params": [p for p in self.parameters() if p.requires_grad], "weight_decay": weight_decay}]

    def on_step_end(self, step: int, max_steps: int) -> None:
        if self.use_ema:
            decay = ema_decay(int(self.ema_updates), power=self.ema_power)
            ema_update_module(self.ema, nn.ModuleDict({"readout": self.readout, "head": self.head}), decay)
            self.ema_updates += 1

    def train(self, mode: bool = True) -> BCGMMPolicy:
        super().train(mode)
        if self.use_ema:
            self.ema.eval()
        return self

    # --- inference ------------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        """Restart the sampling stream (``seed`` makes a rollout's sampled actions reproducible)."""
        if seed is not None:
            self._generator.manual_seed(int(seed))

    @torch.no_grad()
    def predict_action_batch(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """Batched :meth:`predict_action`: ``(B, 1, 5)`` actions in env units."""
        means, stds, logits = self.mixture(obs, inference=True)
        if self.eval_sampling == "mode":
            action = gmm_mode(means, logits)
        else:
            if self.low_noise_eval:
                stds = torch.full_like(stds, self.min_std)
            action = gmm_sample(means.cpu(), stds.cpu(), logits.cpu(), generator=self._generator)
        target = self._target_field().unnormalize(action.to(means.device))
        proprio = torch.as_tensor(obs["proprio"])[:, -1].to(target)
        return self.target_to_action(target, proprio).unsqueeze(1)

    def saliency_target(self, obs: dict[str, np.ndarray], component: int | None, **kw: Any):
        """The low-noise mode action (mean of the most probable mixture component) in normalised action
        units, component ``component``, as a function of the current frame's encoder pixels; the head
        path (feature and proprio normalisation) is :meth:`mixture`. ``kw`` (sampler options of other
        heads) is ignored: the mode is deterministic."""
        from r900ssl.policies.saliency_target import SaliencySetup, Select, resize_to

        self.check_obs(obs)
        enc = self.encoder
        frame = obs["top_rgb"][-1]
        pixels = enc.preprocess(torch.as_tensor(np.ascontiguousarray(frame))[None])
        proprio = torch.as_tensor(np.asarray(obs["proprio"][-1], np.float32))[None].to(pixels.device)

        def action(px: torch.Tensor) -> torch.Tensor:
            feats = enc(px)[:, None]
            means, _, logits = self.mixture(
                {"feature": feats, "proprio": proprio[:, None].expand(feats.shape[0], -1, -1)}
            )
            return gmm_mode(means, logits)

        return SaliencySetup(
            model=Select(action, component),
            pixels=pixels,
            layers_from=enc.encoder,
            num_prefix_tokens=int(getattr(enc.encoder.backbone, "num_prefix_tokens", 0)),
            to_frame=resize_to(frame.shape[:2]),
            describe="BC-GMM low-noise mode action (mean of the most probable component), normalised units"
            + (" (the move from the current pose on relative_dims)" if self.action_frame == "relative" else ""),
        )

    def predict_action(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        self.check_obs(obs)
        batch = {
            "top_rgb": torch.as_tensor(np.ascontiguousarray(obs["top_rgb"]))[None],
            "proprio": torch.as_tensor(np.asarray(obs["proprio"], np.float32))[None],
        }
        was_training = self.training
        self.eval()
        try:
            return self.predict_action_batch(batch)[0].cpu().numpy().astype(np.float32)
        finally:
            self.train(was_training)


register_schema(BCGMMConfig)
