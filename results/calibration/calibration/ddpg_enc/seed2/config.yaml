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
  name: ddpg_enc
  curiosity: none
  finetune_encoder_loss: critic
  objective: null
  encoder_loss: null
  icm_scale: null
  loss_scale: null
  beta: null
  eps: null
  mode: null
  crossmodal_scale: null
  omega: null
  alpha: null
  lam: null
  batch_mean_crossmodal: null
  acting: policy
preset:
  name: calibration
  encoder: lite
  hidden: 1024
  pretrain_frames: 8000
  finetune_frames: 30000
  init_random_frames: 4000
  frames_per_batch: 2
  update_every: 2
  batch_size: 128
  buffer_size: 34000
  n_step: 2
  gamma: 0.99
  tau: 0.01
  lr: 0.0001
  smoothing_std: 0.2
  eval_every: 2000
  log_every: 200
  eval_episodes: 10
  checkpoint_every: 2000
  precision: bf16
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
seed: 2
run_dir: runs/calibration/calibration/ddpg_enc/seed2
resume: true
snapshot: null
export_dir: results/calibration/calibration/ddpg_enc/seed2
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
