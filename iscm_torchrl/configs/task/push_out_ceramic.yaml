# PushOut task: one blue ceramic cube (fine-tuning).
name: push_out_ceramic
env_id: PushOutCeramic-v1
control_mode: pd_ee_pos
max_episode_steps: 50
cube_masses: real          # real: densities x volume (64, 219, 715 g) | reference: the reference env's 0.1, 1, 2 kg
