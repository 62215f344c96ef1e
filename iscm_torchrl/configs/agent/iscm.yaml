# ISCM with the sound-event discriminator (the paper's main agent).
name: iscm
curiosity: iscm
mode: discriminator
alpha: 0.2     # crossmodal weight in the encoder objective
beta: 0.5      # forward-loss weight in L_D
lam: 0.8       # crossmodal weight in the reward
omega: 100.0   # weight of sound samples
eps: 1.0
batch_mean_crossmodal: false   # true: the reference code's batch-mean crossmodal reward
