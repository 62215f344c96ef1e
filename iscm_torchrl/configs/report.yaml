# python -m iscm_torchrl.report preset=study   (another preset's page in its own folder: preset=round3 page=docs/round3)
defaults:
  - report_schema              # the types (configs/schema.py)
  - preset: study              # the study's preset: its runs are <root>/<preset>/...
  - _self_
  - override hydra/job_logging: disabled

root: results                  # the committed small files of finished runs (runs/study: the run directories)
page: docs                     # the page's folder (preset=study's: docs; another preset's: docs/<preset>)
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
