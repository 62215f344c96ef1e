"""``python -m iscm_torchrl.probe run=runs/study/study/iscm/seed0``: what a pre-trained curiosity model rewards
(:mod:`iscm_torchrl.study.probe`)."""

from iscm_torchrl.study.probe import run_probe
from iscm_torchrl.trainer.config_check import hydra_command

main = hydra_command("probe", run_probe)

if __name__ == "__main__":
    main()
