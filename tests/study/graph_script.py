"""A three-step graph driven from the command line, for the resume tests (run as a subprocess).

usage: graph_script.py RUN_DIR [--block-in b] [--param-a N]

Each step appends its name to RUN_DIR/exec.log when it starts executing, so the tests can see which
step functions ran; ``--block-in`` makes that step write ``RUN_DIR/<step>.started`` and then wait
forever, so the test can kill the process in the middle of that step.
"""

import argparse
import json
import sys
import time
from pathlib import Path

from r900ssl.study.graph import Step, StepGraph


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("run_dir")
    ap.add_argument("--block-in", default="")
    ap.add_argument("--param-a", type=int, default=1)
    ap.add_argument("--param-c", type=int, default=1)
    args = ap.parse_args()
    run_dir = Path(args.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)

    def make(name: str, deps=()):
        def fn(ctx):
            with open(run_dir / "exec.log", "a") as f:
                f.write(f"{name}\n")
            (ctx.out / "part1.txt").write_text("half")
            if args.block_in == name:
                (run_dir / f"{name}.started").write_text("1")
                while True:
                    time.sleep(0.05)
            upstream = sum(ctx.result(d)["value"] for d in deps)
            value = ctx.config["param"] + upstream
            (ctx.out / "value.json").write_text(json.dumps(value))
            return {"value": value, "resumed": ctx.resumed}

        return fn

    graph = StepGraph(
        run_dir,
        [
            Step("a", make("a"), config={"param": args.param_a}, outputs=("value.json",)),
            Step("b", make("b", ("a",)), deps=("a",), config={"param": 10}, outputs=("value.json",)),
            Step(
                "c", make("c", ("b",)), deps=("b",), config={"param": args.param_c}, outputs=("value.json",)
            ),
            Step("d", make("d"), config={"param": 100}, outputs=("value.json",)),
        ],
    )
    graph.run()


if __name__ == "__main__":
    sys.exit(main())
