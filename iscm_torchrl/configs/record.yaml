# python -m iscm_torchrl.record run=runs/study/study/iscm/seed0 [stage=finetune_pr] [task=push_out_three]
defaults:
  - record_schema              # the types (configs/schema.py)
  - task: null                 # default: the run's fine-tuning task
  - _self_
  - override hydra/job_logging: disabled

run: null                      # a trainer run directory (required)
stage: finetune_pr             # whose policy: finetune_pr (every curiosity run has it) | finetune_full | finetune_scratch | pretrain
seed: 0
episodes: 1
out: null                      # default: <run>/episode.mp4
size: 336                      # pixels, each of the three panels is size x size
spectrogram_steps: 10          # steps of spectrogram history in the right panel (0.5 s)

hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
