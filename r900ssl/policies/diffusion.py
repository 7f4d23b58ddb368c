"""Diffusion Policy, CNN hybrid (Chi et al., RSS 2023), as used for "DP" in the R900 paper's Tab. VII.

The policy denoises a whole action sequence ``A_t`` of ``horizon`` steps, conditioned on the features
of the last ``n_obs_steps`` observations (Eq. 4 of Chi et al.)::

    A^{k-1} = alpha_k (A^k - gamma_k eps_theta(O_t, A^k, k)) + sigma_k N(0, I)

and is trained with the DDPM noise-prediction loss (Eq. 5) ``MSE(eps, eps_theta(O_t, A^0 + eps_k, k))``.
Of the predicted ``horizon`` steps, ``n_action_steps`` starting at the current observation step are
executed before the policy re-plans (receding horizon, Sec. III-C).

Pieces: :class:`r900ssl.policies.obs_encoder.DiffusionObsEncoder` (ResNet18 + GroupNorm + spatial
softmax, trained end-to-end) -> global condition; :class:`r900ssl.policies.unet1d.ConditionalUnet1D`
(FiLM) -> noise prediction; ``diffusers`` ``DDPMScheduler`` for training and DDPM / DDIM sampling; a
power-law EMA of the weights (:func:`ema_decay`) that is used at inference.

>>> policy = build_policy("diffusion", encoder={"name": "resnet_tiny"}, image_size=32,
...                       down_dims=[16, 32], step_embed_dim=16)  # doctest: +SKIP
>>> policy.predict_action({"top_rgb": frames_2x32x32x3, "proprio": proprio_2x5}).shape  # doctest: +SKIP
(8, 5)
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from r900ssl.engine.ema import ema_decay, ema_update_module
from r900ssl.errors import ConfigError, DataError
from r900ssl.policies import POLICIES
from r900ssl.policies.base import Policy
from r900ssl.policies.config import HeadConfig, register_schema
from r900ssl.policies.obs_encoder import DiffusionObsEncoder, crop_size
from r900ssl.policies.unet1d import ConditionalUnet1D

SAMPLERS = ("ddpm", "ddim")


@torch.no_grad()
def build_schedulers(num_train_timesteps: int, beta_schedule: str, sampler: str, **kw: Any):
    """The training ``DDPMScheduler`` and the sampling scheduler (DDPM or DDIM) with the same betas.

    The original hybrid config: 100 steps, ``squaredcos_cap_v2``, ``fixed_small`` variance,
    ``clip_sample=True`` (actions are normalised to [-1, 1]), epsilon prediction.
    """
    from diffusers import DDIMScheduler, DDPMScheduler

    if sampler not in SAMPLERS:
        raise ConfigError(f"unknown sampler {sampler!r}; choices: {', '.join(SAMPLERS)}")
    common = {
        "num_train_timesteps": int(num_train_timesteps),
        "beta_start": float(kw.get("beta_start", 1e-4)),
        "beta_end": float(kw.get("beta_end", 0.02)),
        "beta_schedule": beta_schedule,
        "clip_sample": bool(kw.get("clip_sample", True)),
        "prediction_type": "epsilon",
    }
    train = DDPMScheduler(variance_type="fixed_small", **common)
    if sampler == "ddpm":
        sample = DDPMScheduler(variance_type="fixed_small", **common)
    else:
        sample = DDIMScheduler(set_alpha_to_one=True, steps_offset=0, **common)
    return train, sample


def diffusion_encoder_spec(spec: dict[str, Any] | str | None) -> dict[str, Any]:
    """The encoder spec of :mod:`r900ssl.policies.frozen` (``name``, ``checkpoint``, ``freeze``,
    ``kwargs``), with ``freeze=False`` by default: Diffusion Policy trains its vision net end-to-end."""
    from r900ssl.policies.frozen import encoder_spec

    spec = {"name": spec} if isinstance(spec, str) else dict(spec or {"name": "resnet18"})
    spec.setdefault("freeze", False)
    return encoder_spec(spec)


def _vision_encoder(spec: dict[str, Any], image_size: int, crop_ratio: float) -> nn.Module:
    """Build the image backbone of an encoder spec for the crops it will see (side
    ``crop_size(image_size, crop_ratio)``; for a ViT rounded down to a multiple of its patch size, and
    the ViT is built for that size; ResNets only record it)."""
    from r900ssl.encoders import build_encoder

    kwargs = dict(spec["kwargs"])
    kwargs.pop("image_size", None)
    probe = build_encoder(spec["name"], **kwargs)  # random init, only to learn the patch size
    crop = crop_size(image_size, crop_ratio, int(probe.patch_size or 1))
    return build_encoder(spec["name"], pretrained=spec["checkpoint"], **kwargs, image_size=crop)


@dataclass
class DiffusionConfig(HeadConfig):
    """Diffusion Policy's options; ``r900ssl/configs/policy/diffusion.yaml`` holds the original's values
    (train_diffusion_unet_hybrid_workspace.yaml)."""

    owner = "diffusion"

    encoder: dict[str, Any] = field(default_factory=lambda: {"name": "resnet18"})
    """the vision net (name, checkpoint, freeze, kwargs), trained end to end from scratch as the original"""
    image_size: int = 128
    """the policy's input side; other frame sizes are area-resized"""
    horizon: int = 16
    """predicted action steps per chunk (R900: a 16-step prediction horizon)"""
    n_obs_steps: int = 2
    """observation history (R900: 2-step observations)"""
    n_action_steps: int = 8
    """executed steps per chunk, from the current step on (R900: 8-step execution)"""
    num_train_timesteps: int = 100
    """DDPM diffusion steps in training"""
    beta_schedule: str = "squaredcos_cap_v2"
    """DDPM noise schedule (fixed_small variance, samples clipped to [-1, 1], epsilon target)"""
    sampler: str = "ddpm"
    """ddpm (all num_train_timesteps steps, the original) | ddim (num_inference_steps steps)"""
    num_inference_steps: int | None = None
    """reverse steps at inference; None = num_train_timesteps (DDPM must run them all)"""
    down_dims: list[int] = field(default_factory=lambda: [512, 1024, 2048])
    """UNet channels per level"""
    kernel_size: int = 5
    """temporal conv kernel"""
    n_groups: int = 8
    """GroupNorm groups inside the UNet"""
    step_embed_dim: int = 128
    """diffusion-step embedding size"""
    crop_ratio: float = 76 / 84
    """random-crop side / frame side in training, centre crop at inference"""
    pool: str = "spatial_softmax"
    """spatial_softmax (robomimic's VisualCore, the hybrid's choice) | avg (global pool)"""
    num_kp: int = 32
    """spatial-softmax keypoints"""
    feature_dim: int = 64
    """image feature size after the keypoint projection"""
    group_norm: bool = True
    """replace every BatchNorm2d by GroupNorm(C // 16, C) (EMA and BatchNorm do not mix)"""
    feature_activation: str = "relu"
    """relu: robomimic's ReLU on the image feature (the reference) | none"""
    pixel_norm: str = "range"
    """range: pixels in [-1, 1] (the reference) | encoder: the encoder's mean and std (a frozen pre-trained one)"""
    use_ema: bool = True
    """evaluate with the EMA weights"""
    ema_power: float = 0.75
    """EMAModel power: decay = 1 - (1 + n / inv_gamma) ** -power"""
    ema_inv_gamma: float = 1.0
    """EMAModel inv_gamma"""
    ema_max_value: float = 0.9999
    """EMAModel max decay"""
    ema_min_value: float = 0.0
    """EMAModel min decay"""
    ema_update_after_step: int = 0
    """EMAModel update_after_step"""
    sample_seed: int | None = None
    """seed of the sampling noise at each reset(); None = the global torch RNG"""

    def __post_init__(self) -> None:
        super().__post_init__()
        self.encoder = diffusion_encoder_spec(self.encoder)
        self.down_dims = [int(d) for d in self.down_dims]
        horizon, n_obs, n_act = int(self.horizon), int(self.n_obs_steps), int(self.n_action_steps)
        if not 1 <= n_obs <= horizon:
            raise ConfigError(f"need 1 <= n_obs_steps <= horizon; found n_obs_steps={n_obs}, horizon={horizon}")
        if not 1 <= n_act <= horizon - n_obs + 1:
            raise ConfigError(
                f"n_action_steps={n_act} does not fit: the executed steps start at the current "
                f"observation (step {n_obs - 1}) of the {horizon}-step horizon; expected 1..{horizon - n_obs + 1}"
            )
        if self.sampler not in SAMPLERS:
            raise ConfigError(f"unknown sampler {self.sampler!r}; choices: {', '.join(SAMPLERS)}")
        total = int(self.num_train_timesteps)
        steps = int(self.num_inference_steps or total)
        if not 1 <= steps <= total:
            raise ConfigError(f"num_inference_steps must be in 1..{total}, got {steps}")
        if self.sampler == "ddpm" and steps != total:
            # DDPM's ancestral sampler skips no steps; fewer steps is what DDIM is for.
            raise ConfigError(
                f"sampler 'ddpm' runs all {total} steps, got num_inference_steps={steps}; "
                "use sampler=ddim for fewer steps"
            )


@POLICIES.register("diffusion")
class DiffusionPolicy(Policy):
    """Diffusion Policy with the CNN-hybrid observation encoder (see the module docstring). Build with
    ``build_policy("diffusion", **options)``; the options are :class:`DiffusionConfig`'s."""

    name = "diffusion"
    config_class = DiffusionConfig

    def __init__(self, **options: Any):
        cfg = DiffusionConfig.from_dict(options)
        super().__init__(cfg.to_dict())
        self.cfg = cfg
        self.n_obs_steps = int(cfg.n_obs_steps)
        self.n_action_steps = int(cfg.n_action_steps)
        self.num_inference_steps = int(cfg.num_inference_steps or cfg.num_train_timesteps)
        self.sample_seed = cfg.sample_seed

        self.obs_encoder = DiffusionObsEncoder(
            _vision_encoder(cfg.encoder, cfg.image_size, cfg.crop_ratio),
            image_size=cfg.image_size,
            crop_ratio=cfg.crop_ratio,
            pool=cfg.pool,
            num_kp=cfg.num_kp,
            feature_dim=cfg.feature_dim,
            group_norm=cfg.group_norm,
            proprio_dim=self.proprio_dim,
            freeze=bool(cfg.encoder["freeze"]),
            feature_activation=cfg.feature_activation,
            pixel_norm=cfg.pixel_norm,
        )
        self.unet = ConditionalUnet1D(
            self.action_dim,
            global_cond_dim=self.n_obs_steps * self.obs_encoder.out_dim,
            step_embed_dim=cfg.step_embed_dim,
            down_dims=cfg.down_dims,
            kernel_size=cfg.kernel_size,
            n_groups=cfg.n_groups,
        )
        if self.horizon % self.unet.horizon_multiple:
            raise ConfigError(
                f"horizon {self.horizon} must be a multiple of {self.unet.horizon_multiple} "
                f"for down_dims={list(cfg.down_dims)} (the UNet halves the sequence per level)"
            )
        self.train_scheduler, self.sample_scheduler = build_schedulers(
            cfg.num_train_timesteps, cfg.beta_schedule, cfg.sampler
        )
        self.use_ema = bool(cfg.use_ema)
        self.ema_kwargs = {
            "inv_gamma": cfg.ema_inv_gamma,
            "power": cfg.ema_power,
            "min_value": cfg.ema_min_value,
            "max_value": cfg.ema_max_value,
            "update_after_step": cfg.ema_update_after_step,
        }
        if self.use_ema:
            # A frozen copy of the trained nets; a sub-module so it is saved in the checkpoint.
            self.ema = nn.ModuleDict(
                {"obs_encoder": copy.deepcopy(self.obs_encoder), "unet": copy.deepcopy(self.unet)}
            )
            self.ema.requires_grad_(False)
            self.register_buffer("ema_updates", torch.zeros((), dtype=torch.long))
        self._generator: torch.Generator | None = None
        self._seed: int | None = None
        self.reset()

    @property
    def horizon(self) -> int:
        """The configured prediction horizon (16): the denoised sequence is longer than the executed chunk."""
        return int(self.config["horizon"])

    def set_sampler(self, sampler: str, num_inference_steps: int | None = None) -> DiffusionPolicy:
        """Switch the reverse process of a trained policy (e.g. DDPM 100 -> DDIM 10) without retraining:
        the betas and the noise predictor are shared; ``config`` is updated so a saved policy keeps it."""
        steps = int(num_inference_steps or self.config["num_train_timesteps"])
        total = int(self.config["num_train_timesteps"])
        if sampler == "ddpm" and steps != total:
            raise ConfigError(
                f"sampler 'ddpm' runs all {total} steps, got num_inference_steps={steps}; use sampler=ddim for fewer steps"
            )
        if not 1 <= steps <= total:
            raise ConfigError(f"num_inference_steps must be in 1..{total}, got {steps}")
        _, self.sample_scheduler = build_schedulers(total, self.config["beta_schedule"], sampler)
        self.config.update(sampler=sampler, num_inference_steps=steps)
        self.num_inference_steps = steps
        return self

    # --- the nets --------------------------------------------------------------------------------
    def trained_modules(self) -> nn.ModuleDict:
        return nn.ModuleDict({"obs_encoder": self.obs_encoder, "unet": self.unet})

    def inference_modules(self) -> tuple[DiffusionObsEncoder, ConditionalUnet1D]:
        """The EMA nets when EMA is on (as DP evaluates), else the trained ones."""
        if self.use_ema:
            return self.ema["obs_encoder"], self.ema["unet"]
        return self.obs_encoder, self.unet

    def param_groups(self, weight_decay: float) -> list[dict]:
        """AdamW groups over the trained nets only (not the EMA copy, not the normaliser)."""
        decay, no_decay = [], []
        for name, p in self.trained_modules().named_parameters():
            if p.requires_grad:
                (no_decay if p.ndim <= 1 or name.endswith(".bias") else decay).append(p)
        return [{"params": decay, "weight_decay": weight_decay}, {"params": no_decay, "weight_decay": 0.0}]

    def on_step_end(self, step: int, max_steps: int) -> None:
        if self.use_ema:
            decay = ema_decay(int(self.ema_updates), **self.ema_kwargs)
            ema_update_module(self.ema, self.trained_modules(), decay)
            self.ema_updates += 1

    def train(self, mode: bool = True) -> DiffusionPolicy:
        super().train(mode)
        if self.use_ema:
            self.ema.eval()  # the EMA copy never trains (no random crop when it is used)
        return self

    # --- conditioning ----------------------------------------------------------------------------
    def global_condition(
        self,
        encoder: DiffusionObsEncoder,
        images: Tensor,
        proprio: Tensor,
        current_pixels: Tensor | None = None,
    ) -> Tensor:
        """``images (B, To, H, W, 3) uint8``, ``proprio (B, To, 5)`` env units -> ``(B, To * (D + 5))``.

        ``current_pixels`` ``(B, 3, h, w)``, if given, are the normalised, cropped pixels of the
        current frame, used instead of ``images[:, -1]`` (saliency differentiates w.r.t. them).
        """
        b, to = proprio.shape[:2]
        if to != self.n_obs_steps or images.shape[1] != to:
            raise DataError(
                f"expected {self.n_obs_steps} observation steps, found images {tuple(images.shape)}, "
                f"proprio {tuple(proprio.shape)}"
            )
        nprop = self.normalizer["proprio"].normalize(proprio.float())
        if current_pixels is None:
            feats = encoder(images.flatten(0, 1), nprop.flatten(0, 1))
            return feats.reshape(b, -1)
        past = encoder.encode_pixels(encoder.normalize_pixels(images[:, :-1].flatten(0, 1)))
        image_feats = torch.cat([past.reshape(b, to - 1, -1), encoder.encode_pixels(current_pixels)[:, None]], 1)
        return torch.cat([image_feats, nprop], dim=-1).reshape(b, -1)

    # --- training --------------------------------------------------------------------------------
    def diffusion_loss(self, global_cond: Tensor, naction: Tensor) -> Tensor:
        """Eq. 5 of Chi et al.: ``MSE(eps, eps_theta(A^0 + noise at step k, k, O))`` with ``k`` uniform."""
        noise = torch.randn_like(naction)
        steps = torch.randint(
            0, self.train_scheduler.config.num_train_timesteps, (naction.shape[0],), device=naction.device
        )
        noisy = self.train_scheduler.add_noise(naction, noise, steps)
        return F.mse_loss(self.unet(noisy, steps, global_cond), noise)

    def training_step(self, batch: dict[str, Any], step: int) -> dict[str, Tensor]:
        device = next(self.unet.parameters()).device
        obs = batch["obs"]
        if "top_rgb" not in obs:
            raise DataError(
                f"Diffusion Policy trains its encoder end-to-end and needs 'top_rgb' frames; found {sorted(obs)}"
            )
        images = self.frames_at_input_size(obs["top_rgb"].to(device))
        proprio = obs["proprio"].to(device)
        action = batch["action"].to(device)
        if action.shape[1:] != (self.horizon, self.action_dim):
            raise DataError(
                f"expected action windows (B, {self.horizon}, {self.action_dim}), found {tuple(action.shape)}"
            )
        cond = self.global_condition(self.obs_encoder, images, proprio)
        loss = self.diffusion_loss(cond, self.normalizer["action"].normalize(action.float()))
        return {"loss": loss}

    # --- inference -------------------------------------------------------------------------------
    def sample_normalized(
        self,
        unet: ConditionalUnet1D,
        global_cond: Tensor,
        generator: torch.Generator | None = None,
        noise: Tensor | None = None,
        ddim_steps: int | None = None,
    ) -> Tensor:
        """Run the reverse process from Gaussian noise -> normalised action sequences ``(B, horizon, action_dim)``.

        ``ddim_steps``, if given, replaces the configured sampler by a deterministic DDIM (eta 0) of
        that many steps with the same betas: with ``noise`` fixed the sample is then a deterministic
        function of ``global_cond``. Differentiable w.r.t. ``global_cond`` (used by saliency); wrap in
        ``no_grad`` otherwise.
        """
        if ddim_steps is None:
            scheduler, steps = self.sample_scheduler, self.num_inference_steps
            kwargs = {"eta": 0.0} if self.config["sampler"] == "ddim" else {}
        else:
            total = int(self.config["num_train_timesteps"])
            if not 1 <= int(ddim_steps) <= total:
                raise ConfigError(f"ddim_steps must be in 1..{total}, got {ddim_steps}")
            _, scheduler = build_schedulers(total, self.config["beta_schedule"], "ddim")
            steps, kwargs = int(ddim_steps), {"eta": 0.0}
        scheduler.set_timesteps(steps, device=global_cond.device)
        shape = (global_cond.shape[0], self.horizon, self.action_dim)
        if noise is None:
            noise = torch.randn(shape, generator=generator, device=global_cond.device)
        trajectory = noise.to(global_cond.dtype)
        for t in scheduler.timesteps:
            eps = unet(trajectory, t, global_cond)
            trajectory = scheduler.step(eps, t, trajectory, generator=generator, **kwargs).prev_sample
        return trajectory

    @torch.no_grad()
    def sample_actions(
        self, images: Tensor, proprio: Tensor, generator: torch.Generator | None = None
    ) -> Tensor:
        """Batched: ``(B, To, H, W, 3) uint8``, ``(B, To, proprio_dim)`` -> full predicted ``(B, horizon, action_dim)`` in env units."""
        encoder, unet = self.inference_modules()
        cond = self.global_condition(encoder, images, proprio)
        return self.normalizer["action"].unnormalize(self.sample_normalized(unet, cond, generator))

    def saliency_target(
        self, obs: dict[str, np.ndarray], component: int | None, ddim_steps: int = 10, seed: int = 0, **kw: Any
    ):
        """The executed first action (step ``n_obs_steps - 1`` of the horizon) of a deterministic DDIM
        sample (``ddim_steps`` steps, eta 0, initial noise from ``seed``) with the inference (EMA) nets,
        normalised action units, component ``component``, as a function of the current frame's centre
        crop; earlier frames are held fixed. Conditioning and reverse process are
        :meth:`global_condition` and :meth:`sample_normalized`."""
        from r900ssl.policies.saliency_target import SaliencySetup, Select, paste_centre

        self.check_obs(obs)
        encoder, unet = self.inference_modules()
        device = next(unet.parameters()).device
        images = torch.as_tensor(np.ascontiguousarray(obs["top_rgb"]), device=device)[None]
        proprio = torch.as_tensor(np.asarray(obs["proprio"], np.float32), device=device)[None]
        encoder.eval()
        pixels = encoder.normalize_pixels(images[0, -1:])  # centre crop (eval mode)
        noise = torch.randn((1, self.horizon, self.action_dim), generator=torch.Generator().manual_seed(int(seed)))
        noise = noise.to(device)
        t_exec = self.n_obs_steps - 1

        def action(px: Tensor) -> Tensor:
            b = px.shape[0]
            cond = self.global_condition(
                encoder, images.expand(b, -1, -1, -1, -1), proprio.expand(b, -1, -1), current_pixels=px
            )
            return self.sample_normalized(unet, cond, noise=noise.expand(b, -1, -1), ddim_steps=ddim_steps)[
                :, t_exec
            ]

        return SaliencySetup(
            model=Select(action, component),
            pixels=pixels.detach(),
            layers_from=encoder,
            num_prefix_tokens=int(getattr(encoder, "num_prefix_tokens", 0)),
            to_frame=paste_centre(tuple(images.shape[2:4]), pixels.shape[-1]),
            describe=(
                f"Diffusion Policy first executed action of a deterministic {ddim_steps}-step DDIM sample "
                "(EMA nets, fixed noise), normalised units; current frame only"
            ),
        )

    def executed_slice(self) -> slice:
        """The executed steps of a predicted sequence: from the current observation step on."""
        start = self.n_obs_steps - 1
        return slice(start, start + self.n_action_steps)

    def reset(self, seed: int | None = None) -> None:
        """Start an episode: the sampling noise is re-seeded with ``seed`` (or ``sample_seed``) so the
        episode's chunks are reproducible; with neither, the global torch RNG is used."""
        self._seed = self.sample_seed if seed is None else seed
        self._generator = None

    def _episode_generator(self, device: torch.device) -> torch.Generator | None:
        """The episode's noise stream on ``device`` (created at the first chunk after ``reset``)."""
        if self._seed is None:
            return None
        if self._generator is None or self._generator.device != device:
            self._generator = torch.Generator(device=device).manual_seed(int(self._seed))
        return self._generator

    def set_normalizer(self, normalizer) -> None:
        """Install the training-set statistics; actions must be min-max normalised to [-1, 1], the
        range the DDPM sampler clips its samples to (``clip_sample=True``)."""
        mode = normalizer["action"].mode
        if mode != "minmax":
            raise ConfigError(
                f"Diffusion Policy needs the 'minmax' action normaliser (samples clip to [-1, 1]); got {mode!r}"
            )
        super().set_normalizer(normalizer)

    def frames_at_input_size(self, frames: Tensor) -> Tensor:
        """``(B, To, H, W, 3)`` uint8 frames resized to ``image_size`` (area interpolation, on the
        frames' device); a no-op when the demonstrations were loaded at ``image_size`` already.
        Training and inference resize the same way."""
        size = self.obs_encoder.image_size
        if tuple(frames.shape[2:4]) == (size, size):
            return frames
        b, to, h, w, c = frames.shape
        x = frames.reshape(b * to, h, w, c).permute(0, 3, 1, 2).float()
        x = F.interpolate(x, size=(size, size), mode="area").round().clamp(0, 255).to(torch.uint8)
        return x.permute(0, 2, 3, 1).reshape(b, to, size, size, c)

    @torch.no_grad()
    def predict_action_batch(self, obs: dict[str, Tensor]) -> Tensor:
        """Batched :meth:`predict_action`: ``top_rgb (B, To, H, W, 3)`` uint8, ``proprio (B, To, 5)`` ->
        the executed ``(B, n_action_steps, 5)`` actions in env units (EMA nets, the episode's noise)."""
        device = next(self.parameters()).device
        if "top_rgb" not in obs:
            raise DataError(
                f"Diffusion Policy needs 'top_rgb' frames (it trains its encoder); found keys {sorted(obs)}"
            )
        images = self.frames_at_input_size(torch.as_tensor(obs["top_rgb"]).to(device))
        proprio = torch.as_tensor(obs["proprio"], dtype=torch.float32).to(device)
        was_training = self.training
        self.eval()
        try:
            actions = self.sample_actions(images, proprio, self._episode_generator(device))
        finally:
            self.train(was_training)
        return actions[:, self.executed_slice()]

    def predict_action(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        self.check_obs(obs)
        batch = {
            "top_rgb": torch.as_tensor(np.ascontiguousarray(obs["top_rgb"]))[None],
            "proprio": torch.as_tensor(np.asarray(obs["proprio"], dtype=np.float32))[None],
        }
        actions = self.predict_action_batch(batch)[0]
        return actions.cpu().numpy().astype(np.float32)


register_schema(DiffusionConfig)
