"""One rank of the 2-process gloo pre-training in tests/pretrain/test_shard_runs.py (a module of its
own so that spawn can import it)."""

import json
import os
import signal
from pathlib import Path

from hydra import compose, initialize_config_dir

from r900ssl import pretrain
from r900ssl.cli import CONFIG_DIR


def run_rank(
    rank: int, world: int, port: int, overrides: list[str], preempt_at: int | None, out: str
) -> None:
    os.environ.update(
        MASTER_ADDR="127.0.0.1",
        MASTER_PORT=str(port),
        RANK=str(rank),
        LOCAL_RANK=str(rank),
        WORLD_SIZE=str(world),
        OMP_NUM_THREADS="1",
    )
    original = pretrain.build_data

    def preempted(cfg, cpu_transform, batch_size):
        data, desc = original(cfg, cpu_transform, batch_size)

        def factory(position):
            for i, batch in enumerate(data(position), start=position):
                if rank == 0 and i == preempt_at - 1:  # only rank 0 is signalled: the ranks stop together
                    os.kill(os.getpid(), signal.SIGTERM)
                yield batch

        return factory, desc

    if preempt_at is not None:
        pretrain.build_data = preempted
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
        cfg = compose("pretrain", overrides=overrides)
    code = 0
    try:
        pretrain.run(cfg)
    except SystemExit as stop:
        code = stop.code
    Path(out, f"exit{rank}.json").write_text(json.dumps(code))
