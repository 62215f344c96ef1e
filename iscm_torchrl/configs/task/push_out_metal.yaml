# PushOut task: one red metal cube.
name: push_out_metal
env_id: PushOutMetal-v1
control_mode: pd_ee_pos
max_episode_steps: 50
cube_masses: real          # real: densities x volume (64, 219, 715 g) | reference: the reference env's 0.1, 1, 2 kg
