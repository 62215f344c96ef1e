# A reduced-scale study on 2 CPU cores: one pre-train plus two fine-tunes in about an hour
# (lite encoder, the reference's 1024-wide MLPs, batch 128, one update every 2 frames).
name: cpu
encoder: lite
hidden: 1024
pretrain_frames: 20000
finetune_frames: 10000
init_random_frames: 1000
frames_per_batch: 200
update_every: 2
batch_size: 128
buffer_size: 20000
n_step: 2
gamma: 0.99
tau: 0.01
lr: 1.0e-4
eval_every: 2000
eval_episodes: 5
checkpoint_every: 2000
