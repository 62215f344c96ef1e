# The whole pipeline in well under 3 minutes on 2 CPU cores (tiny networks, a few hundred frames).
name: smoke
encoder: lite
hidden: 64
pretrain_frames: 300
finetune_frames: 200
init_random_frames: 100
frames_per_batch: 2
update_every: 2          # one update every this many frames
batch_size: 32
buffer_size: 2000
n_step: 2
gamma: 0.99
tau: 0.01
lr: 1.0e-4
smoothing_std: 0.2       # noise on the target's and the actor loss's actions, clipped at 0.3 (the reference); 0: none
eval_every: 200          # frames
log_every: 50
eval_episodes: 1
checkpoint_every: 100    # frames
precision: bf16           # bf16 autocast where the CPU or GPU has it, else fp32 | fp32
radam: fused              # fused: RAdam's rectified steps in the fused Adam kernel (CPU) | foreach: torch.optim.RAdam
update_steps: sequential  # sequential: curiosity, critic, actor each stepped in turn (the reference) | joint: every loss on the models before the update, one backward of their sum
critic_regression: heads  # heads: each of Q1, Q2 regressed to the target (the reference) | min: min(Q1, Q2) alone, only the lower head gets a gradient
compile_frozen_encoder: false  # the compile (about 15 s) would be most of a smoke run
finetune_inits: [full, pr]  # stage=all's fine-tunings: full (encoder, actor, critic), pr (encoder only)
