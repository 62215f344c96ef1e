# python -m iscm_torchrl.listen task=push_out_three seed=0 [policy=random] [out=listen]
defaults:
  - listen_schema              # the types (configs/schema.py)
  - task: push_out_three
  - scene: default            # the scene of both stages (scene=round3: rounds 2-3's env)
  - _self_
  - override hydra/job_logging: disabled

seed: 0
policy: scripted  # scripted | random
out: listen       # writes <out>.wav and <out>.png

hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
