# PushOut task: one red metal cube.
name: push_out_metal
env_id: PushOutMetal-v1
control_mode: pd_ee_pos
max_episode_steps: 50
