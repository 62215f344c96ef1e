task:
  name: push_out_three
  env_id: PushOutThree-v1
  control_mode: pd_ee_pos
  max_episode_steps: 50
scene:
  cube_size: 0.063
  cube_masses: reference
  cube_layout: reference
  ik: reference
  ee_floor: 0.03
  arm_speed: urdf
  gripper: reference
agent:
  name: icm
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
  acting: policy
  actor_warmup: 0
  pre_tanh_weight: 0.0
  stddev_schedule: '0.2'
  seed_hold: 1
preset:
  name: explore
  encoder: lite
  hidden: 1024
  pretrain_frames: 50000
  finetune_frames: 20000
  init_random_frames: 4000
  frames_per_batch: 2
  update_every: 2
  batch_size: 128
  buffer_size: 50000
  n_step: 2
  gamma: 0.99
  tau: 0.01
  lr: 0.0001
  smoothing_std: 0.2
  eval_every: 5000
  log_every: 200
  eval_episodes: 5
  checkpoint_every: 2000
  precision: bf16
  radam: fused
  update_steps: sequential
  critic_regression: heads
  compile_frozen_encoder: true
  finetune_inits:
  - full
  - pr
stage: pretrain
init: full
finetune_task: push_out_ceramic
seed: 1
run_dir: runs/explore/icm/seed1
resume: true
snapshot: null
export_dir: results/explore/icm/seed1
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
