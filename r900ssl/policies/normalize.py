"""Per-dimension normalisation of actions and proprioception, fitted on the training set.

A policy predicts in normalised units and maps back to env units (metres, radians, gripper opening)
with :meth:`FieldNormalizer.unnormalize`. The statistics are buffers, so they travel inside the
policy checkpoint (as Diffusion Policy's ``LinearNormalizer`` and robomimic's obs normalisation).

>>> import torch
>>> norm = FieldNormalizer.fit(torch.tensor([[0.0, 2.0], [1.0, 4.0]]), mode="minmax")
>>> norm.normalize(torch.tensor([[0.5, 4.0]]))
tensor([[0., 1.]])
"""

from __future__ import annotations

import torch
from torch import nn

from r900ssl.errors import ConfigError, DataError

MODES = ("minmax", "gaussian", "identity")
#: What a dimension that is constant in the data becomes: ``centre`` (inputs) is only shifted, never
#: divided by ~0; ``hold`` (what a head predicts) is mapped back to the constant whatever the head outputs.
CONSTANT_DIMS = ("centre", "hold")
# A dimension whose range (or std) is below this is constant in the data (e.g. yaw is always 0 in a
# scripted demonstration set).
_DEGENERATE = 1e-6
#: The fields a head predicts: their constant dimensions are held (``constant="hold"``).
PREDICTED_FIELDS = ("action", "action_relative")


class FieldNormalizer(nn.Module):
    """``y = (x - offset) * scale`` per dimension.

    Modes: ``minmax`` maps the training range to [-1, 1]; ``gaussian`` to zero mean, unit std;
    ``identity`` leaves values unchanged. Constant dimensions get scale 1 (they are only shifted), or,
    fitted with ``constant="hold"``, scale ``1 / 1e-6``: what a head predicts in normalised units then
    maps back to the constant within a micro-unit. Every demonstration kept that dimension fixed (yaw
    in a scripted set), so the policy does too, instead of passing its regression error through
    unscaled: a yaw error of 0.01 rad fed back through a nearly constant proprio yaw reaches the head
    as an input hundreds of ranges away from anything it was trained on.
    """

    def __init__(self, dim: int, mode: str = "minmax"):
        super().__init__()
        if mode not in MODES:
            raise ConfigError(f"unknown normalizer mode {mode!r}; choices: {', '.join(MODES)}")
        self.dim = dim
        self.mode = mode
        self.register_buffer("offset", torch.zeros(dim))
        self.register_buffer("scale", torch.ones(dim))
        self.register_buffer("fitted", torch.zeros((), dtype=torch.bool))

    @classmethod
    def fit(
        cls, data: torch.Tensor, mode: str = "minmax", min_std: float = 0.0, constant: str = "centre"
    ) -> FieldNormalizer:
        """Fit on ``(..., dim)`` samples. ``min_std`` (gaussian mode) floors each dimension's std so that
        a nearly constant dimension is not blown up into noise; ``constant`` (``centre`` | ``hold``) is
        what a constant dimension becomes (see the class)."""
        if constant not in CONSTANT_DIMS:
            raise ConfigError(f"unknown constant {constant!r}; choices: {', '.join(CONSTANT_DIMS)}")
        data = torch.as_tensor(data, dtype=torch.float32).reshape(-1, data.shape[-1])
        if data.shape[0] == 0:
            raise DataError("cannot fit a normalizer on 0 samples; expected at least 1")
        norm = cls(data.shape[-1], mode)
        constant_scale = 1.0 if constant == "centre" else 1.0 / _DEGENERATE
        if mode == "minmax":
            lo, hi = data.min(0).values, data.max(0).values
            half = (hi - lo) / 2
            offset = (hi + lo) / 2
            scale = torch.where(half > _DEGENERATE, 1.0 / half.clamp_min(_DEGENERATE), torch.full_like(half, constant_scale))
        elif mode == "gaussian":
            offset = data.mean(0)
            std = data.std(0, unbiased=False)
            std = torch.where(std > _DEGENERATE, std.clamp_min(float(min_std)), std)
            scale = torch.where(std > _DEGENERATE, 1.0 / std.clamp_min(_DEGENERATE), torch.full_like(std, constant_scale))
        else:
            offset, scale = torch.zeros(data.shape[-1]), torch.ones(data.shape[-1])
        norm.offset.copy_(offset)
        norm.scale.copy_(scale)
        norm.fitted.fill_(True)
        return norm

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.offset) * self.scale

    def unnormalize(self, y: torch.Tensor) -> torch.Tensor:
        return y / self.scale + self.offset

    def extra_repr(self) -> str:
        return f"dim={self.dim}, mode={self.mode!r}"


class Normalizer(nn.Module):
    """One :class:`FieldNormalizer` per field (``action``, ``proprio``), as a module of the policy.

    ``Normalizer.fit({"action": A, "proprio": P}, mode)``; ``norm["action"].unnormalize(y)``. The
    :data:`PREDICTED_FIELDS` hold their constant dimensions, the others centre them.
    """

    FIELDS = ("action", "proprio")

    def __init__(self, dims: dict[str, int] | None = None, mode: str = "minmax"):
        super().__init__()
        dims = dims or {f: 5 for f in self.FIELDS}
        self.fields = nn.ModuleDict({k: FieldNormalizer(d, mode) for k, d in dims.items()})

    @classmethod
    def fit(cls, data: dict[str, torch.Tensor], mode: str = "minmax") -> Normalizer:
        norm = cls({k: int(v.shape[-1]) for k, v in data.items()}, mode)
        for k, v in data.items():
            norm.fields[k] = FieldNormalizer.fit(v, mode, constant="hold" if k in PREDICTED_FIELDS else "centre")
        return norm

    def __getitem__(self, field: str) -> FieldNormalizer:
        if field not in self.fields:
            raise ConfigError(f"unknown normalizer field {field!r}; choices: {', '.join(self.fields)}")
        return self.fields[field]

    @property
    def is_fitted(self) -> bool:
        """Whether the required fields (action, proprio) carry fitted statistics (optional ones may not)."""
        return all(bool(self.fields[f].fitted) for f in self.FIELDS if f in self.fields)

    def add_field(self, field: str, dim: int, mode: str = "gaussian") -> None:
        """Register another field (unfitted: identity until fitted statistics are loaded)."""
        self.fields[field] = FieldNormalizer(dim, mode)

    def load_from(self, other: Normalizer, fields=None) -> None:
        """Copy another normaliser's statistics into this one (keeps this module's identity).

        ``fields``: which fields to copy (default: all of ``other``'s)."""
        for k, f in other.fields.items():
            if fields is not None and k not in fields:
                continue
            if k not in self.fields or self.fields[k].dim != f.dim:
                found = self.fields[k].dim if k in self.fields else "missing"
                raise DataError(f"normalizer field {k!r}: expected size {found}, found {f.dim}")
            self.fields[k].mode = f.mode
            self.fields[k].load_state_dict(f.state_dict())
