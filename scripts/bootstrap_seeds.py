"""Paradigm I at test scale over training seeds: S1 once, then S2 with pi_2 trained by each seed.

Every run is the collector's own command line (``python -m r900ssl.collect +scale=test ...``, the setting
of ``tests/collect/test_bootstrap.py`` and the quickstart's collect step), so an environment set before
the command reaches every training; for example the float path the suite perturbs
(``MKL_CBWR=COMPATIBLE ATEN_CPU_CAPABILITY=default``, ``tests/_helpers/float_path.py``):

    python scripts/bootstrap_seeds.py --seeds 0 1 2 3 4 5 6 7 --out runs/bootstrap_seeds

Prints S1's random rate, then one line per seed: S2 successes of ``--episodes`` with the Wilson 95 %
interval, and whether the interval's lower bound clears S1's rate (the test's bar).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from pathlib import Path


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    p.add_argument("--seeds", type=int, nargs="+", default=list(range(8)), help="training seeds of pi_2")
    p.add_argument("--out", type=Path, default=Path("runs/bootstrap_seeds"), help="folder of the runs")
    p.add_argument("--episodes", type=int, default=20, help="S2 episodes per seed")
    p.add_argument("overrides", nargs="*", help="extra r900ssl.collect overrides for every run")
    return p


def collect(output: Path, *overrides: str) -> None:
    cmd = [sys.executable, "-m", "r900ssl.collect", "+scale=test", f"output={output}", "report=false",
           "policy.trainer.progress=false", *overrides]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)


def main(argv: list[str] | None = None) -> None:
    from r900ssl.collect.store import StageStore
    from r900ssl.eval.metrics import wilson_interval

    args = parser().parse_args(argv)
    s1_dir = args.out / "s1"
    if not (s1_dir / "state.json").exists():
        collect(s1_dir, "+stage=s1", *args.overrides)
    s1 = StageStore(s1_dir, "S1").summaries()
    k1, n1 = sum(e["success"] for e in s1), len(s1)
    print(f"S1 random grasps: {k1}/{n1} = {k1 / n1:.3f}", flush=True)
    for seed in args.seeds:
        run = args.out / f"seed{seed}"
        shutil.rmtree(run, ignore_errors=True)
        shutil.copytree(s1_dir, run)
        t0 = time.perf_counter()
        collect(run, "+stage=s2", f"stage.max_episodes={args.episodes}", f"policy.trainer.seed={seed}", *args.overrides)
        s2 = StageStore(run, "S2").summaries()
        k2, n2 = sum(e["success"] for e in s2), len(s2)
        low, high = wilson_interval(k2, n2)
        verdict = "clears" if low > k1 / n1 else "does not clear"
        print(f"seed {seed}: S2 {k2}/{n2} [{low:.2f}, {high:.2f}] {verdict} S1's rate "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
