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


# The files that take minutes, longest first. `make test` runs files on three workers in collection order
# (--no-loadscope-reorder): started first, these overlap with the many short files instead of running
# alone at the end while the other workers idle.
LONGEST_FILES = (
    "tests/policies/test_varied_starts.py",
    "tests/pretrain/test_slurm.py",
    "tests/objectives/test_compile_bf16.py",
    "tests/pretrain/test_shard_runs.py",
    "tests/test_cli.py",
    "tests/test_extending.py",
    "tests/study/test_training_seeds_study.py",
)


def pytest_collection_modifyitems(config, items):
    rank = {path: i for i, path in enumerate(LONGEST_FILES)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::")[0], len(rank)))  # stable: the rest keep their order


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
