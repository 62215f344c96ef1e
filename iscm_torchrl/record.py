"""``python -m iscm_torchrl.record run=runs/study/study/iscm/seed0``: a trained policy's episodes as MP4 with their
sound (:mod:`iscm_torchrl.study.video`)."""

from iscm_torchrl.study.video import run_record
from iscm_torchrl.trainer.config_check import hydra_command

main = hydra_command("record", run_record)

if __name__ == "__main__":
    main()
