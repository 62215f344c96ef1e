"""Milliseconds of one optimizer step over the agent's parameters: torch.optim.RAdam against FusedRAdam.

Usage: ``python benchmarks/radam.py [--encoder lite] [--hidden 1024] [--steps 20] [--repeats 3]``;
the defaults are the cpu preset's networks. The parameters are those a pre-training update steps
(encoder, ISCM's models, critic, actor: the optimizers :class:`CuriosityDDPG` makes),
with fixed random gradients; both optimizers are first run past RAdam's first 5 steps, so every
timed step is a rectified one (the steps of a run). Rows interleaved, best of ``repeats``; the
last column is each row's speed over ``torch.optim.RAdam``'s multi-tensor step.
"""

from __future__ import annotations

import argparse
import time

import torch
from omegaconf import OmegaConf

from iscm_torchrl.networks import make_agent_modules
from iscm_torchrl.objectives import CuriosityDDPG, ISCMLoss
from iscm_torchrl.trainer.config_check import CONFIG_DIR

from _report import print_table

WARMUP = 6


def main() -> None:
    cpu = OmegaConf.load(CONFIG_DIR / "preset" / "cpu.yaml")
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--encoder", default=cpu.encoder, choices=["lite", "paper"])
    parser.add_argument("--hidden", type=int, default=cpu.hidden)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    torch.manual_seed(0)
    modules = make_agent_modules(4, args.encoder, hidden=args.hidden)
    curiosity = ISCMLoss(modules.feature_dim, 4, hidden=args.hidden)
    # the optimizers a pre-training update makes, over the same weights, once a kind
    optimizers = {name: list(CuriosityDDPG(modules, curiosity, lr=cpu.lr, radam=name).optimizers.values())
                  for name in ("foreach", "fused")}
    params = [p for opt in optimizers["fused"] for group in opt.param_groups for p in group["params"]]
    for p in params:
        p.grad = torch.randn_like(p) * 1e-3
    for opts in optimizers.values():
        for _ in range(WARMUP):
            for opt in opts:
                opt.step()
    times = {name: [] for name in optimizers}
    for _ in range(args.repeats):
        for name, opts in optimizers.items():
            start = time.perf_counter()
            for _ in range(args.steps):
                for opt in opts:
                    opt.step()
            times[name].append((time.perf_counter() - start) / args.steps * 1e3)
    base = min(times["foreach"])
    labels = {"foreach": "torch.optim.RAdam (foreach)", "fused": "FusedRAdam (preset.radam: fused)"}
    rows = [[labels[name], f"{min(t):.1f}", f"{base / min(t):.2f}x"] for name, t in times.items()]
    n = sum(p.numel() for p in params)
    print_table(f"encoder {args.encoder}, hidden {args.hidden}, {n / 1e6:.1f} M parameters in "
                f"{len(optimizers['fused'])} optimizers, "
                f"{torch.get_num_threads()} threads, best of {args.repeats} x {args.steps} steps",
                ["optimizer step", "ms/step", "vs torch.optim.RAdam"], rows)


if __name__ == "__main__":
    main()
