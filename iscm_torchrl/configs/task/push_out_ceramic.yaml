# PushOut task: one blue ceramic cube (fine-tuning).
name: push_out_ceramic
env_id: PushOutCeramic-v1
control_mode: pd_ee_pos
max_episode_steps: 50
