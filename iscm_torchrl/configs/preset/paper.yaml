# The paper's networks and frame counts, for a GPU: the cpu preset with what differs.
defaults:
  - cpu
  - _self_
name: paper
encoder: paper
pretrain_frames: 200000
finetune_frames: 30000
batch_size: 256
buffer_size: 100000
eval_every: 10000
log_every: 1000
eval_episodes: 10
checkpoint_every: 10000
compile_frozen_encoder: false  # fine-tuning's frozen encoder through torch.compile: checked on the CPU only
finetune_inits: [full, pr]  # stage=all's fine-tunings: full (encoder, actor, critic), pr (encoder only)
