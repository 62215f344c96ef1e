# A control: ICM's losses train the encoder on uniform random actions, the policy never acting in
# pre-training (its actor and critic still update); fine-tuned from the encoder alone (-PR). It asks
# whether curiosity's data beats random data for the representation.
defaults:
  - icm
  - _self_
name: icm_random
acting: random                 # pre-training's actions: policy (actor + noise, after the random seed frames) | random (uniform, every frame)
