# python -m iscm_torchrl.demo task=push_out_three seed=0
defaults:
  - demo_schema                # the types (configs/schema.py)
  - task: push_out_three
  - scene: default            # the scene of both stages (scene=round3: rounds 2-3's env)
  - _self_
  - override hydra/job_logging: disabled

seed: 0
# Where the frame strip goes (PNG); empty for none.
frames_png: demo_frames.png

hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
