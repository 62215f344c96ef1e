# The env of rounds 2-3 (2026-12-18 to 12-24): what a run config without a scene node ran on.
cube_size: 0.045
cube_masses: real          # densities x volume: 64, 219, 715 g
cube_layout: jittered      # the reference's spots turned 90 degrees, +-1 cm jitter, yaw
ik: tool_down              # from the rest keyframe, the tool pulled down in the null space
ee_floor: 0.03
arm_speed: real
gripper: closed_open       # -1 closed, +1 open
