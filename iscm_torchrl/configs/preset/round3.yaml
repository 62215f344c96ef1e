# The round-3 study on the fixed arm (python -m iscm_torchrl.study preset=round3, with the control
# agent icm_random): round 2's settings. Pre-training stays at 20,000 frames: round 2's stages took
# 49 hours of stage time, the control adds about 10, so 50,000 frames (about 90 hours) would not fit
# the issue's 40 (the budget in docs/results.md).
defaults:
  - study
  - _self_
name: round3
init_random_frames: 1000             # round 3's seed frames (the cpu preset's before 2026-12-25; the reference's 4,000)
