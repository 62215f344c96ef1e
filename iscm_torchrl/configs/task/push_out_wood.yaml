# PushOut task: one brown wooden cube.
name: push_out_wood
env_id: PushOutWood-v1
control_mode: pd_ee_pos
max_episode_steps: 50
