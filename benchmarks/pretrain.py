"""End-to-end pre-training frames/s with the cpu preset, and where the time goes.

Usage: ``python benchmarks/pretrain.py [--frames 3000] [--agent iscm]``

Runs the trainer in this process (``stage=pretrain``, ``preset=cpu`` with ``--frames`` frames
of which the first 1,000 are random, no intermediate evaluation) in a temporary run directory,
then prints the split the trainer records (collection = env step + sound + policy; updates;
evaluation; checkpoints) and, measured separately in the same run, one env step with and
without the sound transforms.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

import torch
from hydra import compose, initialize_config_module

from iscm_torchrl.envs import make_env
from iscm_torchrl.trainer.allocator import keep_freed_memory
from iscm_torchrl.trainer.runner import run

from _report import print_table


def _env_step(sound: bool, steps: int = 300) -> float:
    env = make_env("push_out_three", sound=sound, seed=0)
    actions = iter(torch.rand(steps + 21, 1, 4) * 2 - 1)

    def policy(td):
        return td.set("action", next(actions))

    env.rollout(20, policy, break_when_any_done=False)
    t = time.perf_counter()
    env.rollout(steps, policy, break_when_any_done=False)
    env.close()
    return (time.perf_counter() - t) / steps


def main() -> None:
    keep_freed_memory()  # as the trainer's command does (iscm_torchrl/trainer/allocator.py)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=3000)
    parser.add_argument("--agent", default="iscm")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as run_dir, initialize_config_module("iscm_torchrl.configs", version_base="1.3"):
        cfg = compose("config", overrides=[f"agent={args.agent}", "preset=cpu", "stage=pretrain", "progress=false",
                                           f"preset.pretrain_frames={args.frames}", f"preset.eval_every={args.frames}",
                                           f"preset.checkpoint_every={args.frames}", f"run_dir={run_dir}"])
        t = time.perf_counter()
        summary = run(cfg)["pretrain"]
        wall = time.perf_counter() - t
    sec = summary["seconds"]
    with_sound, without = _env_step(True), _env_step(False)
    total = sum(sec.values())
    rows = [[part, f"{s:.1f}", f"{100 * s / total:.0f}%"] for part, s in sec.items()]
    rows.append(["whole stage (wall, incl. start-up)", f"{wall:.1f}", ""])
    print_table(f"agent {args.agent}, preset cpu, {summary['frames']} frames ({cfg.preset.init_random_frames} random), "
                f"{summary['updates']} updates of batch {cfg.preset.batch_size}", ["part", "seconds", "share"], rows)
    learn = summary["frames"] - cfg.preset.init_random_frames
    print(f"\nframes/s: {summary['frames'] / total:.1f} overall; "
          f"{learn / (sec['update'] + sec['collect'] * learn / summary['frames']):.1f} once updates run")
    print(f"env step (TorchRL, 3 frames stacked): {1e3 * with_sound:.2f} ms with sound, {1e3 * without:.2f} ms "
          f"without (sound: {1e3 * (with_sound - without):.2f} ms); "
          f"update: {sec['update'] / summary['updates'] * 1e3:.0f} ms")
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
