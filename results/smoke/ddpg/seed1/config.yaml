task:
  name: push_out_three
  env_id: PushOutThree-v1
  control_mode: pd_ee_pos
  max_episode_steps: 50
agent:
  name: ddpg
  curiosity: none
  finetune_encoder_loss: none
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
preset:
  name: smoke
  encoder: lite
  hidden: 64
  pretrain_frames: 300
  finetune_frames: 200
  init_random_frames: 100
  frames_per_batch: 2
  update_every: 2
  batch_size: 32
  buffer_size: 2000
  n_step: 2
  gamma: 0.99
  tau: 0.01
  lr: 0.0001
  eval_every: 200
  log_every: 50
  eval_episodes: 1
  checkpoint_every: 100
  precision: bf16
stage: all
init: full
finetune_task: push_out_ceramic
seed: 1
run_dir: /tmp/pytest-of-root/pytest-22/test_study_runs_each_seed_then0/smoke/ddpg/seed1
resume: true
snapshot: null
export_dir: results/smoke/ddpg/seed1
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
