# The study on 2 CPU cores (python -m iscm_torchrl.study preset=study): the cpu preset's networks with
# 20,000 pre-training frames, both fine-tunings of 20,000 frames (the paper: 30,000; the budget in
# docs/results.md) and the reference's fine-tuning evaluation, 5 episodes every 1,000 frames. fp32 on
# every machine: bf16 autocast runs only where the CPU has it, and a study's runs must compute the same
# thing whichever machine ran them.
defaults:
  - cpu
  - _self_
name: study
pretrain_frames: 20000
finetune_frames: 20000
finetune_inits: [full, pr]
eval_every: 1000
precision: fp32
