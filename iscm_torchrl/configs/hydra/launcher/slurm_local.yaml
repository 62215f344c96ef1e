# The Slurm sweep's launcher run on this machine: submitit's local executor starts each run of the
# multirun as its own job process, as sbatch would on a cluster, and waits for them all. A check of
# the submitit path without a cluster (no partition, no GPU):
#   python -m iscm_torchrl.train -m hydra/launcher=slurm_local preset=smoke agent=ddpg seed=0,1
# Every job of the sweep starts at once: keep the sweep as small as the machine's cores.
defaults:
  - submitit_local

timeout_min: 60
cpus_per_task: 1
gpus_per_node: 0
tasks_per_node: 1
nodes: 1
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
