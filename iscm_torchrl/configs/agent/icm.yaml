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
