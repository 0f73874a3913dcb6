# One training run (a make cell, or each job of a multirun) as a SLURM job through submitit
# (hydra-submitit-launcher's submitit_slurm). On a cluster's login node:
#   make reproduce PRESET=paper LAUNCHER=cell_slurm JOBS=32 \
#     LAUNCHER_ARGS="hydra.launcher.partition=<partition> hydra.launcher.account=<account>"
# A job that reaches its time limit is requeued (max_num_timeout) and, with resume=true (make passes
# it), continues from its folder's last.ckpt (written every 50 steps and every epoch). A GPU cell:
# LAUNCHER_ARGS="hydra.launcher.gpus_per_node=1" ARGS="trainer=gpu" (docs/experiments.md).
defaults:
  - submitit_slurm
timeout_min: 720        # the longest paper-scale cell on one CPU thread: make bench's paper-scale rows
cpus_per_task: 1
tasks_per_node: 1
gpus_per_node: 0
nodes: 1
mem_gb: 8
partition: null
account: null
signal_delay_s: 120     # SIGUSR1 this long before the time limit
max_num_timeout: 5      # requeues after a time-out; each resumes from last.ckpt
array_parallelism: 64
