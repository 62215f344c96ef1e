# The whole pipeline in well under 3 minutes on 2 CPU cores (tiny networks, a few hundred frames):
# the cpu preset with what differs.
defaults:
  - cpu
  - _self_
name: smoke
hidden: 64
pretrain_frames: 300
finetune_frames: 200
init_random_frames: 100
batch_size: 32
buffer_size: 2000
eval_every: 200          # frames
log_every: 50
eval_episodes: 1
checkpoint_every: 100    # frames
compile_frozen_encoder: false  # the compile (about 15 s) would be most of a smoke run
finetune_inits: [full, pr]  # stage=all's fine-tunings: full (encoder, actor, critic), pr (encoder only)
