# r900ssl: the two commands a new user needs are `make quickstart` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# Off-screen MuJoCo rendering on the CPU goes through Mesa (EGL); set MUJOCO_GL=osmesa to switch.
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl
# Keep each test process on one BLAS thread: the suite runs two processes on two cores.
TEST_ENV := OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 LP_NUM_THREADS=1 WANDB_MODE=offline

.PHONY: quickstart test test-fast test-stress setup sysdeps bench gpu-check lint clean

setup: sysdeps $(STAMP)

# Reinstall only when the dependency list changed (the package itself is installed editable).
# robomimic 0.3.0 without its requirements: tests/data checks that robomimic's own dataset utilities open our
# export and its own BC training runs on it; what those modules import is ours (numpy, h5py, tqdm, matplotlib,
# torch) plus termcolor, six and imageio.
$(STAMP): pyproject.toml Makefile
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q -e '.[dev]'
	$(BIN)/pip install -q --no-deps robomimic==0.3.0 termcolor six imageio
	@touch $(STAMP)

# Debian packages for off-screen OpenGL (EGL + Mesa llvmpipe); installed only when missing.
sysdeps:
	@bash scripts/ensure_gl.sh

quickstart: setup
	$(BIN)/python -m r900ssl.study +study=quickstart

# The full suite (what CI runs). Three workers on two cores: the SLURM tests spend minutes waiting for the
# scheduler's time limit, and a third worker keeps both cores busy meanwhile.
test: setup
	$(TEST_ENV) $(BIN)/python -m pytest -n 3 --dist loadfile --no-loadscope-reorder -q

# The suite under stress: a cold inductor cache and a CPU-burning process beside it (scripts/test_stress.sh).
test-stress: setup
	$(TEST_ENV) bash scripts/test_stress.sh

# The fast lane while editing: everything but the tests marked slow (long end-to-end, DDP, kill -9).
test-fast: setup
	$(TEST_ENV) $(BIN)/python -m pytest -n 2 --dist loadfile --no-loadscope-reorder -q -m "not slow"

bench: setup
	$(BIN)/python bench/bench_data.py
	$(BIN)/python bench/bench_sim.py
	$(BIN)/python bench/bench_pretrain.py
	$(BIN)/python bench/bench_policy.py

# One GPU, at most ~8 minutes, no downloads: training images/s and MFU of the paper cells, the batch
# augmentation, the 8-worker loader and an NCCL DDP step, printed and written to gpu_check.json.
gpu-check: setup
	$(BIN)/python bench/gpu_check.py --out gpu_check.json

lint: setup
	$(BIN)/ruff check r900ssl tests bench

clean:
	rm -rf $(VENV) outputs multirun .pytest_cache
