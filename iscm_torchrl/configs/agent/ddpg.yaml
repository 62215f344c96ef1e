# DDPG from scratch: no pre-training, fine-tuning only.
name: ddpg
curiosity: none
