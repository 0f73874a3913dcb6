# One training run (a make cell, or each job of a multirun) as a submitit job on this machine
# (hydra-submitit-launcher's submitit_local): the same command as a SLURM job, without a cluster.
#   make reproduce LAUNCHER=cell_local                  # every cell of make reproduce as one job
#   python train.py -m hydra/launcher=cell_local resume=true building=b1,b2 ...
# Jobs inherit this shell's environment (THREADS, the allocator settings of the Makefile); the job's
# log and pickles are in <job folder>/.submitit/<job id>/.
defaults:
  - submitit_local
timeout_min: 600
cpus_per_task: 1        # the make cells train on one torch thread (THREADS=1)
tasks_per_node: 1
gpus_per_node: 0
nodes: 1
