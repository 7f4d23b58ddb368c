import os

# Off-screen rendering on the CPU, one BLAS thread a test process, wandb never online in tests.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import pytest

pytest.register_assert_rewrite("tests._helpers")  # plain asserts in helpers report their values

import torch

torch.set_num_threads(1)


@pytest.fixture
def rng():
    import numpy as np

    return np.random.default_rng(0)


@pytest.fixture
def compose_as_run():
    """``compose(name, overrides)`` as ``@hydra.main`` would run it: Hydra's output directory is set to the
    resolved ``hydra.run.dir`` (absolute, as Hydra's ``run_job`` makes it), so ``${hydra:...}`` values such
    as ``run_dir`` resolve. Returns the config without its ``hydra`` node."""
    from hydra import compose, initialize_config_dir
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf, open_dict, read_write

    from r900ssl.cli import CONFIG_DIR

    def _compose(name: str, *overrides: str):
        with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
            cfg = compose(name, overrides=list(overrides), return_hydra_config=True)
        HydraConfig.instance().set_config(cfg)  # ${hydra:runtime.choices.*} in hydra.run.dir
        with read_write(cfg.hydra.runtime), open_dict(cfg.hydra.runtime):
            cfg.hydra.runtime.output_dir = os.path.abspath(str(OmegaConf.select(cfg, "hydra.run.dir")))
        HydraConfig.instance().set_config(cfg)
        with open_dict(cfg):
            cfg.pop("hydra")
        return cfg

    return _compose
