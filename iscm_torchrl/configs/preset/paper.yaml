# The paper's networks and frame counts, for a GPU.
name: paper
encoder: paper
hidden: 1024
pretrain_frames: 200000
finetune_frames: 30000
init_random_frames: 4000
frames_per_batch: 2
update_every: 2
batch_size: 256
buffer_size: 100000
n_step: 2
gamma: 0.99
tau: 0.01
lr: 1.0e-4
smoothing_std: 0.2       # noise on the target's and the actor loss's actions, clipped at 0.3 (the reference); 0: none
eval_every: 10000
log_every: 1000
eval_episodes: 10
checkpoint_every: 10000
precision: bf16           # bf16 autocast where the CPU or GPU has it, else fp32 | fp32
radam: fused              # fused: RAdam's rectified steps in the fused Adam kernel (CPU) | foreach: torch.optim.RAdam
update_steps: sequential  # sequential: curiosity, critic, actor each stepped in turn (the reference) | joint: every loss on the models before the update, one backward of their sum
critic_regression: heads  # heads: each of Q1, Q2 regressed to the target (the reference) | min: min(Q1, Q2) alone, only the lower head gets a gradient
compile_frozen_encoder: false  # fine-tuning's frozen encoder through torch.compile: checked on the CPU only
finetune_inits: [full, pr]  # stage=all's fine-tunings: full (encoder, actor, critic), pr (encoder only)
