"""The package as a stranger installs it: a wheel, not the checkout, composes and runs its entry points.

The wheel is built from this checkout and installed without ``-e`` (``--no-deps``) into a fresh virtual
environment whose dependencies come from the suite's own environment, through a ``.pth`` line naming its
site-packages (a path line adds that folder to ``sys.path`` without running the ``.pth`` files in it, so
the suite's editable install stays out). From an empty folder outside the repository it pre-trains a
cell and runs a micro study, whose steps run the wheel's entry points in child processes.
"""

import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _site_packages(prefix: Path) -> Path:
    return Path(sysconfig.get_path("purelib", vars={"base": str(prefix), "platbase": str(prefix)}))


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(python of the fresh environment, an empty working folder outside the repository)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src, dist = tmp / "src", tmp / "dist"
    # A copy of what the wheel is built from: setuptools writes build/ and egg-info/ next to its source.
    shutil.copytree(ROOT / "r900ssl", src / "r900ssl", ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(dist),
                    str(src)], check=True, capture_output=True, cwd=tmp)  # fmt: skip
    (wheel,) = dist.glob("r900ssl-*.whl")
    env_dir = tmp / "fresh"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    python = env_dir / "bin" / "python"
    site = _site_packages(env_dir)
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "-q", "--target", str(site),
                    str(wheel)], check=True, capture_output=True, cwd=tmp)  # fmt: skip
    (site / "suite_dependencies.pth").write_text(str(_site_packages(Path(sys.prefix))) + "\n")
    work = tmp / "work"
    work.mkdir()
    return python, work


def _run(python, work, *args, timeout=600):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    return subprocess.run([str(python), *args], capture_output=True, text=True, timeout=timeout, cwd=work, check=False,
                          env={**env, "OMP_NUM_THREADS": "1", "WANDB_MODE": "offline"})  # fmt: skip


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_the_installed_wheel_is_what_runs_and_it_ships_its_configs(installed):
    python, work = installed
    out = _run(python, work, "-c", "import r900ssl, r900ssl.cli as c; print(r900ssl.__file__); print(c.CONFIG_DIR)")
    assert out.returncode == 0, out.stderr
    module, config_dir = out.stdout.split()
    fresh = python.parents[1]
    assert Path(module).is_relative_to(fresh) and Path(config_dir).is_relative_to(fresh), out.stdout
    assert (Path(config_dir) / "experiment" / "moco_vits.yaml").is_file()
    assert not Path(module).is_relative_to(ROOT)


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_the_installed_wheel_pretrains_a_cell_and_runs_a_micro_study(installed):
    python, work = installed
    out = _run(python, work, "-m", "r900ssl.pretrain", "+experiment=moco_vits", "trainer=cpu_smoke",
               "trainer.max_steps=3", "trainer.progress=false", "run_dir=runs/smoke")
    assert out.returncode == 0, out.stderr[-2000:]
    assert (work / "runs" / "smoke" / "encoder.pt").is_file()
    out = _run(python, work, "-m", "r900ssl.study", "+study=micro", "device=cpu", "saliency.enabled=false",
               "run_dir=runs/micro")
    assert out.returncode == 0, (out.stdout + out.stderr)[-2000:]
    assert (work / "runs" / "micro" / "report.md").is_file()
