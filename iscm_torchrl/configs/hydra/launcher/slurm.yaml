# Spread a hydra multirun over a Slurm cluster with hydra's submitit launcher (optional:
# pip install hydra-submitit-launcher). One job per run, one GPU each:
#   python -m iscm_torchrl.train -m hydra/launcher=slurm preset=paper agent=iscm,icm seed=0,1,2 \
#       hydra.launcher.partition=<your partition>
defaults:
  - submitit_slurm

timeout_min: 720
cpus_per_task: 8
gpus_per_node: 1
tasks_per_node: 1
mem_gb: 64
nodes: 1
