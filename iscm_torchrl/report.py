"""``python -m iscm_torchrl.report preset=study``: the study's results page and figures
(:mod:`iscm_torchrl.study.report`)."""

from iscm_torchrl.study.report import run_report
from iscm_torchrl.trainer.config_check import hydra_command

main = hydra_command("report", run_report)

if __name__ == "__main__":
    main()
