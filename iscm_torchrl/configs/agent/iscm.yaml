# ISCM with the sound-event discriminator (the paper's main agent).
defaults:
  - icm
  - _self_
name: iscm
curiosity: iscm
mode: discriminator
crossmodal_scale: 0.8          # code: crossmodal loss and reward scale
omega: 100.0                   # weight of the sound class
alpha: 0.2                     # paper: crossmodal weight in the encoder objective
lam: 0.8                       # paper: crossmodal weight in the reward
batch_mean_crossmodal: false   # paper: the batch mean of L_C in the reward (code: always)
