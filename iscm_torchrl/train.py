"""The trainer: ``python -m iscm_torchrl.train task=push_out_three agent=iscm preset=cpu``.

``stage=all`` (default) pre-trains on ``task`` with sound and the intrinsic reward only (the
extrinsic reward is logged, never used), then fine-tunes on ``finetune_task`` with sound off and
the encoder frozen, once for each of ``preset.finetune_inits`` (the cpu preset, the main job: ``pr``;
the others: both): ``init=full`` (encoder, actor and the critic's trunk from pre-training; the Q heads
and the target critic fresh, as the reference's ``init_from``) and ``init=pr`` (the encoder only;
actor and critic fresh). ``agent=icm_random``, a control, acts uniformly at random in pre-training
and fine-tunes with ``init=pr`` alone. ``agent=ddpg`` fine-tunes from scratch with its random
encoder frozen (the reference), ``agent=ddpg_enc`` with the encoder trained by the critic (URLB).
Acting and updating interleave: every ``frames_per_batch`` frames, ``frames_per_batch /
update_every`` updates (the presets: 2 frames, one update, as the reference). ``stage=pretrain``,
``stage=finetune`` (with ``init``) and ``stage=eval`` run one part; ``resume=true`` continues the
run in ``run_dir`` from its checkpoints.

Run directory ``run_dir`` (default ``runs/<task>/<agent>/seed<seed>``): ``config.yaml`` (resolved),
``logs/<stage>/scalars/<metric>.csv`` (TorchRL's CSV logger: one file a metric, lines
``frames,value``), ``checkpoints/<stage>.pt`` (periodic, atomic) and ``<stage>_final.pt``,
``summary.json``, and ``provenance.json`` (time, commit and machine of every start). Stages:
``pretrain``, ``finetune_full``, ``finetune_pr``, ``finetune_scratch``. With ``export_dir``, each
finished stage's small files (and pre-training's networks, ``pretrained.pt``) are copied there at
once, and ``resume=true`` rebuilds a ``run_dir`` this machine lacks from them
(:mod:`iscm_torchrl.trainer.export`).

Metrics (CSV names): ``train/episode_reward`` (extrinsic, every finished episode, also in
pre-training), ``train/success``, ``train/<loss or metric>`` (means over the updates of ``log_every`` frames;
with the diagnostics ``q_value``, ``action_saturation``, ``intrinsic_reward_sound`` and
``intrinsic_reward_silent``),
``eval/return`` and ``eval/success`` (deterministic policy, ``eval_episodes`` episodes every
``eval_every`` frames), ``train/fps``, and per finished episode ``explore/impacts``,
``explore/cube_displacement`` and (with sound) ``explore/sound_fraction`` (see
:mod:`iscm_torchrl.trainer.episode_stats`).

The trainer itself is :mod:`iscm_torchrl.trainer`; this module is its command.
"""

from __future__ import annotations

import json
import sys

from omegaconf import DictConfig

from iscm_torchrl.trainer.allocator import keep_freed_memory
from iscm_torchrl.trainer.config_check import check_config, exit_on_config_error, run_checked


def main() -> None:
    import hydra

    @hydra.main(config_path="configs", config_name="config", version_base="1.3")
    @exit_on_config_error
    def _main(cfg: DictConfig) -> None:
        check_config(cfg)  # before the trainer (and torch) is imported: bad input is refused at once
        from iscm_torchrl.trainer.runner import run

        keep_freed_memory()  # each update's large tensors reuse the same pages (iscm_torchrl/trainer/allocator.py)
        print(json.dumps(run(cfg), indent=2))

    try:
        run_checked(_main, "config")
    except KeyboardInterrupt:  # the checkpoints are atomic: the run goes on from its last one
        print("interrupted: continue the run with the same command and resume=true", file=sys.stderr)
        raise SystemExit(130) from None


if __name__ == "__main__":
    main()
