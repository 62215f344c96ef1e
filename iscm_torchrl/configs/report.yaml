# python -m iscm_torchrl.report preset=study   (round 3: preset=round3 page=docs/round3)
defaults:
  - report_schema              # the types (configs/schema.py)
  - preset: study              # the study's preset: its runs are <root>/<preset>/...
  - _self_
  - override hydra/job_logging: disabled

root: results                  # the committed small files of finished runs (runs/study: the run directories)
page: docs                     # the page's folder (round 2: docs; round 3: page=docs/round3)
notes: ${page}/results_notes.md  # hand-written text put in verbatim (what changed and why), if it exists
figures_dir: ${page}/figures
results: ${page}/results.md
bins: 10                       # frame windows a curve is averaged in

hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
