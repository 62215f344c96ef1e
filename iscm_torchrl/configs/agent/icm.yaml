# ICM: vision-only curiosity.
name: icm
curiosity: icm
objective: code                # code (the paper's code, default) | paper (the paper's equations)
encoder_loss: curiosity        # pre-training: curiosity (the reference) | critic | none
finetune_encoder_loss: none    # fine-tuning: the encoder frozen (the reference)
icm_scale: 0.2                 # code: reward icm_scale*log(|dF|+1), loss loss_scale*icm_scale*(|dF|+|dI|)
loss_scale: 0.2
beta: 0.5                      # paper: forward-loss weight in L_D
eps: 1.0                       # paper: inside the reward's log
acting: policy                 # pre-training's actions: policy (actor + noise, after the random seed frames) | random (uniform, every frame)
# pre-training's exploration remedies (issue 57; each default is the reference's agent, fine-tuning always is)
actor_warmup: 0                # updates before the actor's first step: a critic warm-up (TD3's delayed actor)
pre_tanh_weight: 0.0           # weight of a penalty on the actor's squared pre-tanh outputs (rlkit's policy_pre_activation_weight)
stddev_schedule: "0.2"         # acting noise std: a constant or linear(init,final,frames) (the paper's code's form)
seed_hold: 1                   # seed frames: frames each uniform random action is held
