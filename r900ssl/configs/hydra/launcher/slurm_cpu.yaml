# @package hydra.launcher
# SLURM on a CPU-only cluster: python -m r900ssl.pretrain -m +experiment=moco_vits,dino_vits trainer=cpu_smoke hydra/launcher=slurm_cpu
# One process per job (no GPUs, no DDP); each sweep cell is one task of a job array.
# Timeout/preemption as hydra/launcher=slurm: SIGUSR2 (submitit, before the limit) or SIGTERM (preemption)
# -> the trainer saves run_dir/checkpoints/last.pt -> the job is requeued and resumes there.
defaults:
  - submitit_slurm

partition: null  # SLURM partition (null: the cluster's default)
account: null  # SLURM account, if your cluster needs one
qos: null  # quality of service
nodes: 1  # nodes per job
gpus_per_node: null  # no GPUs requested
tasks_per_node: 1  # one training process per job
cpus_per_task: 2  # the training process + its loader workers (set trainer.num_workers to cpus_per_task - 1)
mem_gb: 8  # host memory per job (GB)
timeout_min: 240  # wall-clock limit per job (min); longer runs are requeued and resume
signal_delay_s: 60  # submitit's SIGUSR2 this long before the limit: time to finish a step and save
max_num_timeout: 20  # requeues allowed after timeouts/preemptions
array_parallelism: 256  # sweep cells running at once
additional_parameters: {requeue: true}  # sbatch --requeue: SLURM may requeue the job after preemption
setup: []  # shell lines run before srun (module load ..., source venv)
