task:
  name: push_out_three
  env_id: PushOutThree-v1
  control_mode: pd_ee_pos
  max_episode_steps: 50
  cube_masses: real
agent:
  name: icm_random
  curiosity: icm
  finetune_encoder_loss: none
  objective: code
  encoder_loss: curiosity
  icm_scale: 0.2
  loss_scale: 0.2
  beta: 0.5
  eps: 1.0
  mode: null
  crossmodal_scale: null
  omega: null
  alpha: null
  lam: null
  batch_mean_crossmodal: null
  acting: random
preset:
  name: round3
  encoder: lite
  hidden: 1024
  pretrain_frames: 20000
  finetune_frames: 20000
  init_random_frames: 1000
  frames_per_batch: 2
  update_every: 2
  batch_size: 128
  buffer_size: 20000
  n_step: 2
  gamma: 0.99
  tau: 0.01
  lr: 0.0001
  smoothing_std: 0.2
  eval_every: 1000
  log_every: 200
  eval_episodes: 5
  checkpoint_every: 2000
  precision: fp32
  radam: fused
  update_steps: sequential
  critic_regression: heads
  compile_frozen_encoder: true
  finetune_inits:
  - full
  - pr
stage: all
init: full
finetune_task: push_out_ceramic
seed: 4
run_dir: /work/runs3/study/round3/icm_random/seed4
resume: true
snapshot: null
export_dir: /work/main/results/round3/icm_random/seed4
threads: 1
logger:
  tensorboard: false
  wandb: false
collector:
  workers: 0
env:
  num_envs: 1
  device: null
progress: false
