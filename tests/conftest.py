import os

# Off-screen rendering on the CPU, one BLAS thread a test process, wandb never online in tests.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import pytest

pytest.register_assert_rewrite("tests._helpers")  # plain asserts in helpers report their values

import torch

import r900ssl.engine.trainer  # noqa: F401  (stores trainer/schema, which the trainer configs start from)
from r900ssl.objectives import load_all as load_objectives
from r900ssl.policies import load_all as load_heads

torch.set_num_threads(1)
load_heads(), load_objectives()  # each stores <group>/<name>_schema, which its config starts from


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
    "tests/test_wheel.py",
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



# Time margin: each test should finish in at most a third of its timeout, measured as CI runs the suite
# (setup and call; the summary lists the tests that did not: wall-clock is reported, never asserted).
# The figures ride on the reports' user_properties, so that under xdist the controller sees them.
_MARGIN = 3
_over_margin: list[tuple[str, float, float]] = []


def _timeout_of(item) -> float:
    marker = item.get_closest_marker("timeout")
    if marker is not None and marker.args:
        return float(marker.args[0])
    return float(item.config.getini("timeout") or 0)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    if call.when in ("setup", "call"):
        item._r900_seconds = getattr(item, "_r900_seconds", 0.0) + call.duration
    if call.when == "call":
        outcome.get_result().user_properties.append(("r900_margin", (item._r900_seconds, _timeout_of(item))))


def pytest_runtest_logreport(report):
    for key, value in report.user_properties:
        if key == "r900_margin" and value[1] and value[0] > value[1] / _MARGIN:
            _over_margin.append((report.nodeid, *value))


def pytest_terminal_summary(terminalreporter):
    if _over_margin:
        terminalreporter.section(f"tests over 1/{_MARGIN} of their timeout")
        for nodeid, seconds, limit in sorted(_over_margin, key=lambda r: -r[1] / r[2]):
            terminalreporter.write_line(f"{seconds:7.1f} s of {limit:.0f} s  {nodeid}")
