# python -m iscm_torchrl.report preset=cpu
defaults:
  - preset: cpu                # the study's preset: its runs are <root>/<preset>/...
  - _self_
  - override hydra/job_logging: disabled

root: runs/study
figures_dir: docs/figures
results: docs/results.md
bins: 10                       # frame windows a curve is averaged in

hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
