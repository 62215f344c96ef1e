# The main job on 2 CPU cores (lite encoder, the reference's 1024-wide MLPs, batch 128, one update
# every 2 frames interleaved with acting): a short pre-training, then the paper's 30,000 fine-tuning
# frames from the pre-trained encoder, under 30 minutes here (docs/performance.md).
name: cpu
encoder: lite
hidden: 1024
pretrain_frames: 8000
finetune_frames: 30000
init_random_frames: 4000   # seed frames of uniform random actions (the reference's and URLB's)
frames_per_batch: 2        # act 2 frames, then update once (the reference)
update_every: 2
batch_size: 128
buffer_size: 30000        # every transition of a stage (no wrap: a resume is exact)
n_step: 2
gamma: 0.99
tau: 0.01
lr: 1.0e-4
smoothing_std: 0.2       # noise on the target's and the actor loss's actions, clipped at 0.3 (the reference); 0: none
eval_every: 2000
log_every: 200            # frames between log lines of the update metrics
eval_episodes: 5
checkpoint_every: 2000
precision: bf16           # bf16 autocast where the CPU or GPU has it, else fp32 | fp32
radam: fused              # fused: RAdam's rectified steps in the fused Adam kernel (CPU) | foreach: torch.optim.RAdam
update_steps: sequential  # sequential: curiosity, critic, actor each stepped in turn (the reference) | joint: every loss on the models before the update, one backward of their sum
critic_regression: heads  # heads: each of Q1, Q2 regressed to the target (the reference) | min: min(Q1, Q2) alone, only the lower head gets a gradient
compile_frozen_encoder: true  # fine-tuning's frozen encoder through torch.compile (inductor, weights frozen): 4-8% faster, about 15 s compiling
finetune_inits: [pr]      # stage=all's fine-tunings: pr (encoder only) | full (encoder, actor, critic) | both; the main job's one
