# python -m iscm_torchrl.probe run=runs/study/study/iscm/seed0 [episodes=4] [seed=0]
defaults:
  - probe_schema               # the types (configs/schema.py)
  - _self_
  - override hydra/job_logging: disabled

run: null                      # a trainer run directory with a finished pre-training (required)
episodes: 4                    # episodes of each behaviour (policy, random, scripted)
seed: 0                        # of the env, the actions' noise and the augmentation

hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
