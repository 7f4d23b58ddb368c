"""Which processes form a distributed group: only torchrun's, or the tasks of an srun step of several tasks.

Environments as each launcher writes them (the variables that matter); a process that is not a rank
runs alone instead of waiting for peers that never come. A rank whose peers never join, or a node
with fewer GPUs than its local ranks, stops with one line.
"""

import socket
import subprocess
import sys

import pytest

from r900ssl.engine.dist import check_local_gpu, slurm_step_ranks
from r900ssl.errors import DistSetupError

ALLOCATION_OF_8 = {"SLURM_JOB_ID": "4242", "SLURM_NTASKS": "8", "SLURM_JOB_NODELIST": "node1",
                   "SLURM_PROCID": "0", "SLURM_LOCALID": "0"}  # fmt: skip


def test_the_tasks_of_an_srun_step_of_eight_are_eight_ranks():
    env = {**ALLOCATION_OF_8, "SLURM_STEP_ID": "0", "SLURM_STEP_NUM_TASKS": "8", "SLURM_PROCID": "5",
           "SLURM_LOCALID": "5", "SLURM_LAUNCH_NODE_IPADDR": "10.0.0.7"}  # fmt: skip
    ranks = slurm_step_ranks(env)
    assert ranks == {"RANK": "5", "WORLD_SIZE": "8", "LOCAL_RANK": "5", "MASTER_ADDR": "10.0.0.7",
                     "MASTER_PORT": str(20000 + 4242 % 40000)}  # fmt: skip


@pytest.mark.parametrize(
    "case, env",
    [
        # torchrun: it has set RANK and WORLD_SIZE itself; SLURM's variables are not read
        ("torchrun", {**ALLOCATION_OF_8, "SLURM_STEP_ID": "0", "SLURM_STEP_NUM_TASKS": "8", "RANK": "3",
                      "WORLD_SIZE": "4", "LOCAL_RANK": "3"}),
        # plain python in an sbatch script of 8 tasks: the batch step, no srun
        ("sbatch without srun", {**ALLOCATION_OF_8, "SLURM_STEP_ID": "4294967291"}),
        # a shell inside `salloc -n 8`: an allocation, no step at all
        ("salloc", dict(ALLOCATION_OF_8)),
        # the study's child (or gpu_check) run by one task of a one-task step inside an 8-task allocation
        ("one-task step", {**ALLOCATION_OF_8, "SLURM_STEP_ID": "1", "SLURM_STEP_NUM_TASKS": "1"}),
        ("no SLURM", {}),
    ],
)
def test_a_process_that_is_not_a_task_of_a_multi_task_step_gets_no_ranks_from_slurm(case, env):
    assert slurm_step_ranks(env) is None, case


def test_sbatch_without_srun_runs_as_one_process_instead_of_waiting():
    """The issue's reproduction: an 8-task allocation's variables and no step; the process must not join a group."""
    env = {**ALLOCATION_OF_8, "SLURM_STEP_ID": "4294967291", "PATH": "/usr/bin:/bin"}
    code = "from r900ssl.engine import dist; print(dist.init_distributed('cpu'), dist.world_size())"
    out = subprocess.run([sys.executable, "-c", code], check=False, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "1"]


def test_a_node_with_fewer_gpus_than_local_ranks_is_refused_in_one_line():
    check_local_gpu(3, 4)
    with pytest.raises(DistSetupError, match=r"^LOCAL_RANK 5 but 4 GPUs visible on ") as err:
        check_local_gpu(5, 4)
    assert "\n" not in str(err.value)


def test_a_rank_whose_peers_never_join_stops_after_the_timeout_with_how_many_joined():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {"RANK": "0", "WORLD_SIZE": "2", "LOCAL_RANK": "0", "MASTER_ADDR": "127.0.0.1", "MASTER_PORT": str(port),
           "PATH": "/usr/bin:/bin"}  # fmt: skip
    code = (
        "from r900ssl.engine import dist\n"
        "from r900ssl.errors import DistSetupError\n"
        "try:\n    dist.init_distributed('cpu', timeout_s=2)\n"
        "except DistSetupError as err:\n    print(err)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], check=False, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    line = out.stdout.strip()
    assert "\n" not in line and line.startswith(f"rank 0 of WORLD_SIZE=2 gave up on the other ranks at 127.0.0.1:{port}")
    assert "after 2 s (trainer.dist_timeout_s)" in line and "1/2 clients joined" in line
