# python -m iscm_torchrl.study preset=study seeds=5
defaults:
  - study_schema               # the types (configs/schema.py)
  - preset: cpu                      # smoke | cpu | calibration | study | round3 | explore | round4 | paper (the trainer's presets)
  - task: push_out_three             # pre-training task
  - scene: default            # the scene of both stages (scene=round3: rounds 2-3's env)
  - _self_
  - override hydra/job_logging: disabled

seeds: 5                             # seeds 0 .. seeds-1
agents: [ddpg, ddpg_enc, icm, iscm, iscm_reg]  # the paper's variants and DDPG-Enc; each pre-training agent gives two variants (init=full, init=pr), the control icm_random one (init=pr)
finetune_task: push_out_ceramic
root: runs/study                     # runs land in <root>/<preset>/<agent>/seed<seed>
results: results                     # each finished stage's small files in <results>/<preset>/<agent>/seed<seed>
jobs: 2                              # runs side by side (hydra's joblib launcher), each on cores / jobs threads
progress: true                       # the trainer's tqdm bars
dry_run: false                       # print the plan and the trainer's command, run nothing

hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
