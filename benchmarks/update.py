"""Updates per second of the ISCM and ICM agents: the reference in plain PyTorch against ours.

Usage: ``python benchmarks/update.py [--batch 128] [--updates 6] [--encoder lite] [--hidden 1024]
[--repeats 3] [--device cpu]``; the defaults are the cpu preset's networks and batch.

Rows per agent, all from one run, interleaved so that each sees the same machine state:

- ``plain PyTorch fp32``: the paper code's update written by hand (``reference_update.py``: the
  reference's float ``grid_sample`` augmentation, ``/ 255 - 0.5``, one RAdam per network, NCHW);
- ``TorchRL fp32``: :class:`~iscm_torchrl.objectives.CuriosityDDPG` in fp32 (our composition:
  TensorDict losses, DDPGLoss, SoftUpdate; the uint8 shift, the folded pixel scaling,
  channels-last convolutions, foreach RAdam), the same semantics (``tests/test_parity.py``);
- ``bf16, foreach RAdam``: the cpu preset before the fused RAdam step (torch.optim.RAdam's own; left
  out where bf16 resolves to fp32, when it is the row above);
- ``cpu preset``: the trainer's settings (``preset.precision``, bf16 autocast where the CPU has it,
  and ``preset.radam``, the fused RAdam step).

Every update is first run past RAdam's first 5 steps (momentum SGD, not the steps of a run).

The last column is each row's speed over the plain fp32 update. Targets: ``cpu preset`` at 2x or
more; ``TorchRL fp32`` at 0.9x or more (the composition costs under 10%).
"""

from __future__ import annotations

import argparse
import copy
import time

import torch
from omegaconf import OmegaConf
from tensordict import TensorDict

from iscm_torchrl.allocator import keep_freed_memory
from iscm_torchrl.config_check import CONFIG_DIR
from iscm_torchrl.networks import make_agent_modules
from iscm_torchrl.objectives import CuriosityDDPG, ICMLoss, ISCMLoss
from iscm_torchrl.train import resolve_precision

from _report import print_table
from reference_update import ReferenceUpdate

A = 4
WARMUP = 6  # updates before timing: RAdam's rectified steps begin at the 6th


def make_batch(b: int, seed: int = 0, device: str = "cpu") -> TensorDict:
    g = torch.Generator().manual_seed(seed)
    px = lambda: torch.randint(0, 256, (b, 9, 84, 84), generator=g, dtype=torch.uint8)  # noqa: E731
    spectrogram = -torch.ones(b, 3, 32, 32)
    spectrogram[: b // 3, :, :8, :8] = torch.rand(b // 3, 3, 8, 8, generator=g)
    return TensorDict({"pixels": px(), "action": torch.rand(b, A, generator=g) * 2 - 1, "spectrogram": spectrogram,
                       ("next", "pixels"): px(), ("next", "reward"): torch.randn(b, 1, generator=g),
                       ("next", "done"): torch.zeros(b, 1, dtype=torch.bool),
                       ("next", "terminated"): torch.zeros(b, 1, dtype=torch.bool),
                       "steps_to_next_obs": torch.full((b, 1), 2)}, batch_size=[b]).to(device)


def plain_batch(td: TensorDict) -> dict[str, torch.Tensor]:
    return {"pixels": td["pixels"], "action": td["action"], "next_pixels": td["next", "pixels"],
            "reward": td["next", "reward"], "steps": td["steps_to_next_obs"], "spectrogram": td["spectrogram"]}


def _rate(update, batch, n: int) -> float:
    update(batch)  # warm-up
    _sync(batch)
    t = time.perf_counter()
    for _ in range(n):
        update(batch)
    _sync(batch)
    return n / (time.perf_counter() - t)


def _sync(batch) -> None:
    if torch.cuda.is_available():
        torch.cuda.synchronize()


def main() -> None:
    keep_freed_memory()  # as the trainer's command does (iscm_torchrl/allocator.py)
    cpu = OmegaConf.load(CONFIG_DIR / "preset" / "cpu.yaml")
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=cpu.batch_size)
    parser.add_argument("--updates", type=int, default=6)
    parser.add_argument("--encoder", default=cpu.encoder, choices=["lite", "paper"])
    parser.add_argument("--hidden", type=int, default=cpu.hidden)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    args = parser.parse_args()
    batch = make_batch(args.batch, device=args.device)
    preset_precision = resolve_precision(cpu.precision, args.device)
    rows = []
    for agent, cls in (("ISCM", ISCMLoss), ("ICM", ICMLoss)):
        torch.manual_seed(0)
        modules = make_agent_modules(A, args.encoder, hidden=args.hidden)
        curiosity = cls(modules.feature_dim, A, hidden=args.hidden)
        for m in (modules.encoder, modules.actor, modules.critic, curiosity):
            m.to(args.device)
        plain = ReferenceUpdate(modules.encoder.module, modules.actor.module, modules.critic.module, curiosity)
        updates = {"plain PyTorch fp32": (plain, plain_batch(batch))}
        settings = {}  # (precision, radam) -> row; one row a setting (bf16 may resolve to fp32)
        for key, name in ((("fp32", "foreach"), "TorchRL fp32"),
                          ((preset_precision, "foreach"), f"{preset_precision}, foreach RAdam"),
                          ((preset_precision, cpu.radam), f"cpu preset ({preset_precision}, {cpu.radam} RAdam)")):
            settings.setdefault(key, name)
        for (precision, radam), name in settings.items():
            ours = CuriosityDDPG(*copy.deepcopy((modules, curiosity)), precision=precision, radam=radam)
            updates[name] = (ours, batch)
        for update, data in updates.values():
            for _ in range(WARMUP):
                update(data)
        rates = {name: [] for name in updates}
        for _ in range(args.repeats):
            for name, (update, data) in updates.items():
                rates[name].append(_rate(update, data, args.updates))
        base = max(rates["plain PyTorch fp32"])
        for name, r in rates.items():
            rows.append([f"{name}, {agent}+DDPG",
                         f"{max(r):.2f}", f"{1000 / max(r):.0f}", f"{max(r) / base:.2f}x"])
    print_table(f"encoder {args.encoder}, hidden {args.hidden}, batch {args.batch}, device {args.device}, "
                f"{torch.get_num_threads()} threads, best of {args.repeats} x {args.updates} updates",
                ["update", "updates/s", "ms/update", "vs plain fp32"], rows)


if __name__ == "__main__":
    main()
