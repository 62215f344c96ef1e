"""A scripted PushOut episode: renders it and prints the contact impulses of every step.

``python -m iscm_torchrl.demo task=push_out_three seed=0`` runs the scripted pusher
(:mod:`iscm_torchrl.tasks.scripted`) through the TorchRL env, prints one line per step with each
cube's impact impulse (N*s, summed over the step's substeps), partner and scrape, and writes the
84x84 camera frame of every second step side by side to ``frames_png`` (default
``demo_frames.png``; ``frames_png=`` for none).
"""

from __future__ import annotations

import time
from pathlib import Path

from omegaconf import DictConfig

from iscm_torchrl.materials import MATERIAL_NAMES
from iscm_torchrl.trainer.config_check import check_output_file, check_scene, hydra_command


def demo(cfg: DictConfig) -> None:
    """Run the command on ``cfg`` (configs/demo.yaml)."""
    check_scene(cfg)
    if cfg.frames_png:
        check_output_file(Path(cfg.frames_png), "frames_png")
    # The simulator stack loads after the checks, so that bad input is refused in a moment.
    import torch

    from iscm_torchrl.envs import make_env
    from iscm_torchrl.media import save_frame_strip
    from iscm_torchrl.tasks import PARTNER_NAMES
    from iscm_torchrl.tasks.scripted import scripted_push_actions
    from iscm_torchrl.trainer.build import env_kwargs

    env = make_env(cfg.task.env_id, seed=cfg.seed, **env_kwargs(cfg, cfg.task))
    td = env.reset()
    names = [MATERIAL_NAMES[i] for i in td["material_id"][0].tolist()]
    print(f"{cfg.task.env_id}, seed {cfg.seed}: cubes {', '.join(names)}")
    print("step  " + "  ".join(f"{n:>24s}" for n in names) + "   (impact N*s / partner / scrape W)")
    frames = [td["pixels"][0]]
    t0 = time.perf_counter()
    for step, action in enumerate(scripted_push_actions(env.maniskill_env)):
        td = env.step(td.set("action", action))["next"]
        frames.append(td["pixels"][0])
        imp = td["impact_impulse"][0]  # [C, S]
        cells = []
        for c in range(imp.shape[0]):
            k = int(imp[c].argmax())
            partner = PARTNER_NAMES[int(td["impact_partner"][0, c, k])]
            cells.append(f"{imp[c].sum():8.4f} {partner:>6s} {td['scrape'][0, c].sum():7.3f}")
        print(f"{step:4d}  " + "  ".join(f"{x:>24s}" for x in cells))
        if td["done"].item():
            break
    wall = time.perf_counter() - t0
    print(f"success: {td['success'].item()} after {step + 1} steps ({(step + 1) / wall:.0f} steps/s)")
    if cfg.frames_png:
        save_frame_strip(torch.stack(frames), cfg.frames_png)
        print(f"frames: {cfg.frames_png}")
    env.close()


main = hydra_command("demo", demo)


if __name__ == "__main__":
    main()
