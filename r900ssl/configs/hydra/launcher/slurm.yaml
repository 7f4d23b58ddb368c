# @package hydra.launcher
# SLURM through hydra-submitit-launcher: python -m r900ssl.pretrain -m +experiment=moco_vits,moco_r18 hydra/launcher=slurm
# One task per GPU; r900ssl.engine.dist turns the SLURM task variables into torch.distributed's env://.
# Preemption/timeout: submitit sends SIGUSR2 before the limit (SLURM sends SIGTERM on preemption); the trainer
# finishes the step, saves run_dir/checkpoints/last.pt, then submitit requeues the job, which resumes there.
defaults:
  - submitit_slurm

partition: null  # SLURM partition (set it for your cluster)
account: null  # SLURM account, if your cluster needs one
qos: null  # quality of service
nodes: 1  # nodes per job
gpus_per_node: 8  # GPUs per node
tasks_per_node: ${.gpus_per_node}  # one process per GPU (DDP)
cpus_per_task: 10  # loader workers + main process per GPU
mem_gb: 400  # host memory per node (GB)
timeout_min: 4320  # wall-clock limit per job (min); longer runs are requeued and resume
signal_delay_s: 120  # submitit's SIGUSR2 this long before the limit: time to finish a step and save
max_num_timeout: 20  # requeues allowed after timeouts/preemptions
additional_parameters: {requeue: true}  # sbatch --requeue: SLURM may requeue the job after preemption
setup: []  # shell lines run before srun (module load ..., source venv)
