# DDPG from scratch: no pre-training, fine-tuning only, its random encoder frozen (the reference's).
name: ddpg
curiosity: none
finetune_encoder_loss: none    # none (the reference) | critic (URLB's DDPG: agent=ddpg_enc)
