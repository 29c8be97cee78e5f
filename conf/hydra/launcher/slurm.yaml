# @package hydra.launcher
# Slurm launcher for the sweeps (hydra-submitit-launcher: `pip install -e ".[cluster]"`), docs/sweeps.md.
# One sweep job = one Slurm job (an array task) with one GPU. Select it with hydra/launcher=slurm and
# set the values for your cluster here or on the command line, e.g.
#   python -m deltaloco.train -m +sweep=main hydra/launcher=slurm hydra.launcher.partition=gpu
defaults:
  - submitit_slurm

partition: null           # sbatch --partition
account: null             # sbatch --account
qos: null                 # sbatch --qos
constraint: null          # e.g. h100
timeout_min: 2880         # [min] per job (48 h); a 30,000-iteration run may need several jobs: see below
nodes: 1
tasks_per_node: 1         # one trainer process per job (multi-GPU runs use torchrun instead)
gpus_per_node: 1
cpus_per_task: 16
mem_gb: 64
# On the timeout signal submitit requeues the job this many times; the requeued job finds its run
# unfinished and resumes it from the latest checkpoint (train.if_exists=skip_or_resume).
max_num_timeout: 10
signal_delay_s: 120       # [s] the signal comes this long before timeout_min
array_parallelism: 64     # jobs of one sweep running at once
setup: null               # shell lines run before the job, e.g. ["module load cuda", "source venv/bin/activate"]
additional_parameters: {} # any other sbatch option, e.g. {mail-type: END}
