# DDPG from scratch with the encoder trained by the critic loss, as URLB's DDPGAgent trains it.
defaults:
  - ddpg
  - _self_
name: ddpg_enc
finetune_encoder_loss: critic
