# SLURM through submitit (hydra-submitit-launcher): every trial of a multirun is one SLURM job.
#   python train.py -m --config-dir sweeps hydra/launcher=slurm +sweep=orientnet_lr \
#     hydra.launcher.partition=<partition> hydra.launcher.account=<account>
# DDP inside a job: set tasks_per_node = gpus_per_node = trainer.devices (trainer=ddp); Lightning
# reads the SLURM environment. Jobs write their checkpoints to their own folder; a job that was
# stopped resumes with ckpt_path=last and the same hydra.sweep.dir.
defaults:
  - submitit_slurm
timeout_min: 240
nodes: 1
tasks_per_node: 1
gpus_per_node: 1
cpus_per_task: 8
mem_gb: 32
partition: null
account: null
array_parallelism: 16
signal_delay_s: 120        # SIGUSR1 this long before the time limit
max_num_timeout: 0
