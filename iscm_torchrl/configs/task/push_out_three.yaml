# PushOut task: three cubes: wood, metal, ceramic (pre-training).
name: push_out_three
env_id: PushOutThree-v1
control_mode: pd_ee_pos
max_episode_steps: 50
