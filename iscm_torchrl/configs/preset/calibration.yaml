# The calibration's learning check (docs/results_notes.md, "Calibrating the task", C4):
# python -m iscm_torchrl.study preset=calibration agents=[ddpg_enc] seeds=3 root=runs/calibration
# results=results/calibration. The cpu preset's networks and update (bf16 where the CPU has it), the
# paper's 30,000 fine-tuning frames (the reference's 4,000 seed frames among them, as URLB counts), a
# buffer that holds them all (34,000: room to spare), and 10 evaluation episodes every 2,000 frames (the
# criterion reads the last evaluation).
defaults:
  - cpu
  - _self_
name: calibration
finetune_frames: 30000
buffer_size: 34000
eval_episodes: 10
