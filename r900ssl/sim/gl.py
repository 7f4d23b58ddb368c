"""Process-wide OpenGL set-up that has to happen before MuJoCo opens its first rendering context.

triton (which torch, timm, torchvision and diffusers import lazily) and Mesa's llvmpipe EGL driver both
carry LLVM: importing triton after a MuJoCo EGL context exists segfaults the process. Importing triton
first makes the import order of the simulator and the models irrelevant. ``import r900ssl.sim`` does it,
so every environment built through this package is covered; code that renders first and trains later in
one process (collection stages, tests) may call :func:`preload_triton` itself to say so.
"""

from __future__ import annotations

import functools


@functools.cache
def preload_triton() -> bool:
    """Import triton now, before any EGL context; returns whether it is installed (a no-op without it)."""
    try:
        import triton  # noqa: F401
    except ImportError:
        return False
    return True
