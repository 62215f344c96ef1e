# Issue 57's pre-training runs (docs/results_notes.md, "Exploring in pre-training"):
# python -m iscm_torchrl.train stage=pretrain preset=explore agent=iscm seed=0. The study's networks,
# update and 4,000 seed frames, pre-training 50,000 frames into a buffer that holds them all, one
# evaluation every 5,000 frames (the windows of the exploration table). bf16 where the CPU has it
# (the cpu preset's; the study's fp32 halves the update rate): a deviation named in the notes.
defaults:
  - study
  - _self_
name: explore
pretrain_frames: 50000
buffer_size: 50000
eval_every: 5000
checkpoint_every: 2000
precision: bf16
