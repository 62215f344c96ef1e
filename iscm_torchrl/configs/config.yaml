# python -m iscm_torchrl.train task=push_out_three agent=iscm preset=cpu stage=all seed=0
defaults:
  - train_schema               # the types (configs/schema.py)
  - task: push_out_three       # pre-training task (with sound)
  - scene: default            # the scene of both stages (scene=round3: rounds 2-3's env)
  - agent: iscm                # iscm | iscm_reg | icm | icm_random (a control) | ddpg | ddpg_enc
  - preset: cpu                # smoke (a minute) | cpu (the main job, under 30 minutes here) | calibration | study | round3 | explore | round4 | paper (GPU)
  - _self_
  - override hydra/job_logging: disabled

stage: all                     # all | pretrain | finetune | eval
init: full                     # finetune alone: full (encoder, actor, critic) | pr (encoder only)
finetune_task: push_out_ceramic
seed: 0
run_dir: runs/${task.name}/${agent.name}/seed${seed}
resume: false                  # true: continue the run in run_dir from its last checkpoint
snapshot: null                 # finetune/eval: a checkpoint file; default: run_dir's pre-training one
# export_dir: each finished stage's small files (config, summary, provenance, CSV logs; pretrained.pt,
# pre-training's networks) are copied there; resume=true rebuilds a lost run_dir from them
export_dir: null
threads: null                  # torch's CPU threads; null: torch's default (the cores)
logger:
  tensorboard: false           # CSV is always written; these are optional (torchrl loggers)
  wandb: false                 # offline unless WANDB_MODE says otherwise
collector:
  workers: 0                   # >0: MultiSyncCollector with that many worker processes
env:
  num_envs: 1                  # >1: ManiSkill's GPU simulator (physx_cuda), needs CUDA
  device: null                 # cpu | cuda; default: cuda when num_envs > 1
progress: true                 # tqdm bar

hydra:
  run:
    dir: .
  sweep:
    dir: runs/multirun
    subdir: ${hydra.job.num}
  output_subdir: null
  job:
    chdir: false
