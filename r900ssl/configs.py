"""OmegaConf resolvers shared by the Hydra configs; importing this module registers them (idempotent).

``${r900.steps:epochs,num_frames,batch_size}`` is ``epochs x (num_frames // batch_size)``: the optimisation
steps of a recipe given in epochs over the cell's frame count (a partial last batch is dropped, as the
original recipes' loaders do; fewer frames than one batch give 0 steps, which the trainer refuses).

>>> from omegaconf import OmegaConf
>>> OmegaConf.create({"s": "${r900.steps:300,700000,4096}"}).s
51000
"""

from __future__ import annotations

from omegaconf import OmegaConf

from r900ssl.errors import ConfigError


def steps(epochs: int, num_frames: int, batch_size: int) -> int:
    """``epochs x (num_frames // batch_size)`` optimisation steps."""
    epochs, num_frames, batch_size = int(epochs), int(num_frames), int(batch_size)
    if batch_size < 1:
        raise ConfigError(f"a global batch of {batch_size} samples; it must be >= 1")
    return epochs * (num_frames // batch_size)


def register_resolvers() -> None:
    OmegaConf.register_new_resolver("r900.steps", steps, replace=True)


register_resolvers()
