"""OmegaConf resolvers shared by the Hydra configs; importing this module registers them (idempotent).

``${r900.steps:epochs,num_frames,batch_size}`` is ``epochs x (num_frames // batch_size)``: the optimisation
steps of a recipe given in epochs over the cell's frame count (a partial last batch is dropped, as the
original recipes' loaders do; fewer frames than one batch give 0 steps, which the trainer refuses).

``${r900.run_dir:DEFAULT}`` is what an entry point's ``hydra.run.dir`` is set to. The run folder is Hydra's
output directory (``run_dir: ${hydra:runtime.output_dir}``), so ``hydra.run.dir=X`` moves everything to X.
When ``run_dir`` itself is set to a path (``run_dir=X`` on the command line, or a config file), Hydra's
folder follows it, and ``run_dir`` is that path; otherwise it is ``DEFAULT``. Reading ``run_dir`` here would
be circular while it is the Hydra interpolation, so its unresolved value decides.

``${r900.folder_of:PATH,FALLBACK}`` is the folder holding ``PATH`` when ``PATH`` exists, else ``FALLBACK`` (an
output folder next to a mistyped input path is never created; the entry point then reports the path).

>>> from omegaconf import OmegaConf
from omegaconf.errors import InterpolationResolutionError
>>> OmegaConf.create({"s": "${r900.steps:300,700000,4096}"}).s
51000
>>> OmegaConf.create({"run_dir": "${hydra:runtime.output_dir}", "d": "${r900.run_dir:runs/a}"}).d
'runs/a'
>>> OmegaConf.create({"run_dir": "/tmp/x", "d": "${r900.run_dir:runs/a}"}).d
'/tmp/x'
>>> OmegaConf.create({"d": "${r900.folder_of:/no/such/policy.pt,outputs}"}).d
'outputs'
"""

from __future__ import annotations

import os
from pathlib import Path

from omegaconf import OmegaConf
from omegaconf.errors import InterpolationResolutionError

from r900ssl.errors import ConfigError

HYDRA_OUTPUT_DIR = "hydra:runtime.output_dir"  # what an unset run_dir interpolates


def steps(epochs: int, num_frames: int, batch_size: int) -> int:
    """``epochs x (num_frames // batch_size)`` optimisation steps."""
    epochs, num_frames, batch_size = int(epochs), int(num_frames), int(batch_size)
    if batch_size < 1:
        raise ConfigError(f"a global batch of {batch_size} samples; it must be >= 1")
    return epochs * (num_frames // batch_size)


def hydra_run_dir(default: str, *, _root_) -> str:
    """``run_dir`` when the config sets it to a path, else ``default`` (see the module docstring)."""
    node = _root_._get_node("run_dir", throw_on_missing_key=False) if "run_dir" in _root_ else None
    raw = None if node is None else node._value()
    if raw is None or (isinstance(raw, str) and HYDRA_OUTPUT_DIR in raw.replace(" ", "")):
        return str(default)
    return str(_root_.run_dir)


def run_dir_of(cfg) -> Path:
    """``cfg.run_dir`` as a path; a one-line ``ConfigError`` when it is Hydra's output directory but the
    config was composed outside a Hydra run (``hydra.compose`` in Python), where that directory does not exist."""
    try:
        return Path(str(cfg.run_dir))
    except InterpolationResolutionError as err:
        if "HydraConfig" not in str(err):
            raise
        raise ConfigError("run_dir is Hydra's output directory, which exists only under @hydra.main; "
                          "pass run_dir=<folder> when composing the config in Python") from None


def folder_of(path: str | None, fallback: str) -> str:
    """The folder holding ``path`` (``.`` for a bare file name) when ``path`` exists, else ``fallback``."""
    if path is None or not os.path.exists(str(path)):
        return str(fallback)
    return os.path.dirname(str(path)) or "."


def register_resolvers() -> None:
    OmegaConf.register_new_resolver("r900.steps", steps, replace=True)
    OmegaConf.register_new_resolver("r900.run_dir", hydra_run_dir, replace=True)
    OmegaConf.register_new_resolver("r900.folder_of", folder_of, replace=True)


register_resolvers()
