"""Gaussian-mixture action likelihood for BC-GMM (robomimic's ``GMMActorNetwork``, Mandlekar et al. 2021).

The head outputs, per sample, ``K`` mixture logits ``w``, means ``mu_k`` and raw scales ``s_k`` over the
``D``-dimensional action. With diagonal components

    sigma_k = softplus(s_k) + min_std
    log p(a) = logsumexp_k [ log_softmax(w)_k + sum_d log N(a_d; mu_kd, sigma_kd) ]

and the training loss is the mean negative log-likelihood ``-log p(a)``. Densities of a continuous
variable exceed 1 once sigma is small, so the NLL goes negative as the fit tightens: that is expected,
which is why training logs PE (mean absolute error of a decoded action) separately.

At evaluation robomimic's ``low_noise_eval`` replaces every sigma by ``min_std`` (1e-4): see
:func:`gmm_sample` and :func:`gmm_mode`.

>>> import torch
>>> mu, s, w = torch.zeros(2, 5, 3), torch.zeros(2, 5, 3), torch.zeros(2, 5)
>>> gmm_nll(mu, gmm_scales(s), w, torch.zeros(2, 3)).shape
torch.Size([2])
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

MIN_STD = 1e-4  # robomimic GMMActorNetwork min_std


def gmm_scales(raw: torch.Tensor, min_std: float = MIN_STD) -> torch.Tensor:
    """Component standard deviations from the head's raw outputs: ``softplus(raw) + min_std``."""
    return F.softplus(raw) + min_std


def gmm_log_prob(
    means: torch.Tensor, scales: torch.Tensor, logits: torch.Tensor, x: torch.Tensor
) -> torch.Tensor:
    """Log-density of ``x`` (B, D) under the diagonal mixture ``means, scales`` (B, K, D), ``logits`` (B, K)."""
    z = (x.unsqueeze(1) - means) / scales
    log_normal = -0.5 * z.pow(2) - scales.log() - 0.5 * math.log(2 * math.pi)  # (B, K, D)
    return torch.logsumexp(F.log_softmax(logits, dim=-1) + log_normal.sum(-1), dim=-1)


def gmm_nll(means: torch.Tensor, scales: torch.Tensor, logits: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """Per-sample negative log-likelihood ``-log p(x)`` (B,). Can be negative (a density, not a probability)."""
    return -gmm_log_prob(means, scales, logits, x)


def gmm_mode(means: torch.Tensor, logits: torch.Tensor) -> torch.Tensor:
    """The mean of the most probable component (B, D): the deterministic low-noise action."""
    k = logits.argmax(dim=-1)
    return means[torch.arange(means.shape[0], device=means.device), k]


def gmm_sample(
    means: torch.Tensor,
    scales: torch.Tensor,
    logits: torch.Tensor,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """One draw per sample (B, D): a component from ``softmax(logits)``, then its Gaussian.

    With ``scales = min_std`` everywhere this is robomimic's low-noise evaluation
    (``MixtureSameFamily(...).sample()`` with sigma = 1e-4).
    """
    probs = F.softmax(logits, dim=-1)
    k = torch.multinomial(probs, 1, generator=generator).squeeze(-1)
    rows = torch.arange(means.shape[0], device=means.device)
    noise = torch.randn(means[rows, k].shape, generator=generator, device=means.device, dtype=means.dtype)
    return means[rows, k] + scales[rows, k] * noise


def gmm_distribution(means: torch.Tensor, scales: torch.Tensor, logits: torch.Tensor):
    """The same mixture as a ``torch.distributions.MixtureSameFamily`` (for analysis and tests)."""
    import torch.distributions as D

    components = D.Independent(D.Normal(loc=means, scale=scales), 1)
    return D.MixtureSameFamily(D.Categorical(logits=logits), components)
