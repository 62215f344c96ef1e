# The round-4 study, ready for its issue: python -m iscm_torchrl.study preset=round4, its page
# python -m iscm_torchrl.report preset=round4 page=docs/round4 (beside round 3's, docs/rounds.yaml).
# The study's settings on the calibrated scene (the defaults since issue 56) with the reference's 4,000
# seed frames, fine-tuning at the paper's length, 30,000 frames (into the cpu preset's 30,000 buffer:
# no wrap), and the pre-training length that issue 57's rule gave: 20,000 frames, no window of its
# 50,000-frame runs qualifying (docs/results_notes.md, "How long until curiosity explores").
defaults:
  - study
  - _self_
name: round4
pretrain_frames: 20000
finetune_frames: 30000
