# The PushOut scene of both stages, at its defaults (iscm_torchrl/scene.py: the reference env's facts
# and, where it leaves a setting open, the calibration's choice, docs/results_notes.md). Override any:
# scene.cube_size=0.07 (m), scene.cube_masses=reference|real, scene.cube_layout=reference|jittered,
# scene.ik=reference|tool_down, scene.ee_floor=0.05 (m), scene.arm_speed=real|urdf,
# scene.gripper=reference|closed_open.
