"""``python -m iscm_torchrl.study preset=round3 seeds=5``: the study's command
(:mod:`iscm_torchrl.study.runner`)."""

from iscm_torchrl.study.runner import run_study
from iscm_torchrl.trainer.config_check import hydra_command

main = hydra_command("study", run_study)

if __name__ == "__main__":
    main()
