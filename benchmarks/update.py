"""Updates per second of the ISCM and ICM agents: the reference in plain PyTorch against ours.

Usage: ``python benchmarks/update.py [--batch 128] [--updates 6] [--encoder lite] [--hidden 1024]
[--repeats 3] [--device cpu] [--matmul-size 2048]``; the defaults are the cpu preset's networks and batch.

Rows per agent, all from one run, interleaved so that each sees the same machine state:

- ``plain PyTorch fp32``: the paper code's update written by hand (``iscm_torchrl/objectives/reference_update.py``: the
  reference's float ``grid_sample`` augmentation, ``/ 255 - 0.5``, one RAdam per network, NCHW);
- ``TorchRL fp32``: :class:`~iscm_torchrl.objectives.CuriosityDDPG` in fp32 (our composition:
  TensorDict losses, DDPGLoss, SoftUpdate; the uint8 shift, the folded pixel scaling,
  channels-last convolutions, foreach RAdam), the same semantics (``tests/objectives/test_parity.py``);
- ``bf16, foreach RAdam``: the cpu preset before the fused RAdam step (torch.optim.RAdam's own; left
  out where bf16 resolves to fp32, when it is the row above);
- ``cpu preset``: the trainer's settings (``preset.precision``, bf16 autocast where the CPU has it,
  and ``preset.radam``, the fused RAdam step).

The same rows for a fine-tuning update (DDPG on the frozen encoder, the reference's plain update
as its baseline), and one more: the cpu preset with its frozen encoder compiled
(``preset.compile_frozen_encoder``).

Every update is first run past RAdam's first 5 steps (momentum SGD, not the steps of a run).

Per row: updates per second, the update's FLOPs (convolutions and matrix products, forward and
backward, counted with the formulas of torch's flop registry, those of ``FlopCounterMode``; the
optimizer steps and elementwise work are not counted), its GFLOP/s, and that rate as a fraction of
this machine's own matrix-product rate in the row's precision (a ``--matmul-size`` square
``torch.mm``, 2048 by default, in each precision the rows use, timed once in every round beside the
rows and the best of the ``--repeats`` rounds taken); and the speed over the plain fp32 update.
Targets: ``cpu preset`` at 60% or more of the matmul rate of its precision (issue 36); ``TorchRL
fp32`` at 0.9x or more of plain fp32 (the composition costs under 10%). Then the profile of the cpu
preset's ISCM update: its ten kernels (ATen operators) with the most time of their own on the CPU, per
update; and that update's matrix products, each timed alone in its own shapes, strides and dtype
(what those shapes run at outside the update, against the big product's rate: the limit the
update's products have on this CPU), the ten with the most time an update and a line for all of them.
"""

from __future__ import annotations

import argparse
import collections
import copy
import time

import torch
from omegaconf import OmegaConf
from tensordict import TensorDict
from torch.profiler import ProfilerActivity, profile
from torch.utils._python_dispatch import TorchDispatchMode
from torch.utils.flop_counter import flop_registry, mm_flop

from iscm_torchrl.networks import make_agent_modules
from iscm_torchrl.objectives import CuriosityDDPG, ICMLoss, ISCMLoss
from iscm_torchrl.objectives.reference_update import ReferenceUpdate
from iscm_torchrl.trainer.allocator import keep_freed_memory
from iscm_torchrl.trainer.build import resolve_precision
from iscm_torchrl.trainer.config_check import CONFIG_DIR

from _report import print_table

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


def _rate(update, batch, n: int, repeats: int = 1) -> float:
    """Calls a second of ``update(batch)``: the best of ``repeats`` timings of ``n`` calls, after one untimed."""
    update(batch)  # warm-up
    best = 0.0
    for _ in range(repeats):
        _sync(batch)
        t = time.perf_counter()
        for _ in range(n):
            update(batch)
        _sync(batch)
        best = max(best, n / (time.perf_counter() - t))
    return best


def matmul_rate(dtype: torch.dtype, device: str, n: int = 2048) -> float:
    """GFLOP/s of an ``n`` x ``n`` matrix product in ``dtype``: one timing of 10 products, after one untimed."""
    a, b = (torch.randn(n, n, device=device).to(dtype) for _ in range(2))
    torch.mm(a, b)
    _sync(None)
    t = time.perf_counter()
    for _ in range(10):
        torch.mm(a, b)
    _sync(None)
    return 10 * 2 * n**3 / (time.perf_counter() - t) / 1e9


class FlopCount(TorchDispatchMode):
    """Sums the FLOPs of the operators torch's flop registry knows (convolutions, matrix products).

    (torch's ``FlopCounterMode`` counts with the same registry, but its module tracker cannot hash
    TensorDict parameters.)"""

    def __init__(self):
        super().__init__()
        self.total = 0

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        out = func(*args, **kwargs)
        if func._overloadpacket in flop_registry:
            self.total += flop_registry[func._overloadpacket](*args, **kwargs, out_val=out)
        return out


def update_flops(update, batch) -> float:
    """FLOPs of one call of ``update`` on ``batch``: convolutions and matrix products, both passes."""
    with FlopCount() as counter:
        update(batch)
    return counter.total


def top_kernels(update, batch, n: int, rows: int = 10) -> list[list[str]]:
    """The ``rows`` ATen operators with the most self time over ``n`` updates: ms and calls an update, share."""
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(n):
            update(batch)
    events = [e for e in prof.key_averages() if e.key.startswith("aten::")]
    total = sum(e.self_cpu_time_total for e in events)
    events.sort(key=lambda e: e.self_cpu_time_total, reverse=True)
    return [[e.key, f"{e.self_cpu_time_total / n / 1000:.1f}", f"{e.count / n:.0f}",
             f"{e.self_cpu_time_total / total:.0%}"] for e in events[:rows]]


class ProductShapes(TorchDispatchMode):
    """Counts the matrix products (``mm``, ``addmm``) an update calls, by operator, operand shapes,
    strides, dtype and device."""

    def __init__(self):
        super().__init__()
        self.calls = collections.Counter()

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        name = str(func._overloadpacket)
        if name in ("aten.mm", "aten.addmm"):
            x, y = args[-2:] if name == "aten.addmm" else args[:2]
            self.calls[(name, tuple(x.shape), tuple(y.shape), x.stride(), y.stride(), x.dtype, x.device)] += 1
        return func(*args, **(kwargs or {}))


def product_rates(update, batch, repeats: int, peak: dict[str, float], rows: int = 10
                  ) -> tuple[list[list[str]], str]:
    """Each matrix product of one ``update`` call timed alone (its shapes, strides and dtype, best of
    ``repeats`` x 20): the ``rows`` with the most time a call of the update, and a line for all of them."""
    with ProductShapes() as recorder:
        update(batch)
    timed, total_flop, total_s = [], 0, 0.0
    for (name, xs, ys, xst, yst, dtype, device), calls in recorder.calls.items():
        x, y = (torch.empty_strided(shape, stride, dtype=dtype, device=device).normal_()
                for shape, stride in ((xs, xst), (ys, yst)))
        bias = torch.randn(ys[1], dtype=dtype, device=device)
        product = (lambda: torch.addmm(bias, x, y)) if name == "aten.addmm" else (lambda: torch.mm(x, y))
        seconds = 1 / _rate(lambda _: product(), None, 20, repeats)
        flop = mm_flop(xs, ys)  # addmm counts as mm in the registry too
        precision = "bf16" if dtype == torch.bfloat16 else "fp32"
        total_flop, total_s = total_flop + flop * calls, total_s + seconds * calls
        timed.append((seconds * calls, [f"{name.removeprefix('aten.')} {xs[0]}x{xs[1]} @ {ys[0]}x{ys[1]}"
                                        + (" (transposed)" if yst[0] == 1 and ys[0] > 1 else ""), f"{calls}",
                                        f"{seconds * calls * 1000:.2f}", f"{flop / seconds / 1e9:.0f}",
                                        f"{flop / seconds / 1e9 / peak[precision]:.0%} of {precision}"]))
    timed.sort(key=lambda t: t[0], reverse=True)
    summary = (f"all {len(timed)} shapes, {sum(recorder.calls.values())} calls: {total_flop / 1e9:.2f} GFLOP in "
               f"{total_s * 1000:.1f} ms timed alone, {total_flop / total_s / 1e9:.0f} GFLOP/s")
    return [row for _, row in timed[:rows]], summary


def _sync(batch) -> None:
    if torch.cuda.is_available():
        torch.cuda.synchronize()


def main() -> None:
    keep_freed_memory()  # as the trainer's command does (iscm_torchrl/trainer/allocator.py)
    cpu = OmegaConf.load(CONFIG_DIR / "preset" / "cpu.yaml")
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=cpu.batch_size)
    parser.add_argument("--updates", type=int, default=6)
    parser.add_argument("--encoder", default=cpu.encoder, choices=["lite", "paper"])
    parser.add_argument("--hidden", type=int, default=cpu.hidden)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--matmul-size", type=int, default=2048)
    args = parser.parse_args()
    batch = make_batch(args.batch, device=args.device)
    preset_precision = resolve_precision(cpu.precision, args.device)
    dtypes = {name: dtype for name, dtype in (("fp32", torch.float32), ("bf16", torch.bfloat16))
              if name in ("fp32", preset_precision)}
    # The matmul is timed in every round beside the updates and its best taken, so that the rate the
    # rows are set against comes from the same machine states as theirs (one timing at the start
    # read 120 and 173 GFLOP/s in two runs minutes apart on one machine).
    matmul = {name: [] for name in dtypes}
    measured, profiled = [], None
    for agent, cls in (("ISCM+DDPG", ISCMLoss), ("ICM+DDPG", ICMLoss), ("fine-tuning", None)):
        torch.manual_seed(0)
        modules = make_agent_modules(A, args.encoder, hidden=args.hidden)
        curiosity = cls(modules.feature_dim, A, hidden=args.hidden) if cls is not None else None
        for m in (modules.encoder, modules.actor, modules.critic, curiosity):
            if m is not None:
                m.to(args.device)
        plain = ReferenceUpdate(modules.encoder.module, modules.actor.module, modules.critic.module, curiosity,
                                encoder_trains=curiosity is not None)
        updates = {"plain PyTorch fp32": (plain, plain_batch(batch), "fp32")}
        preset = (preset_precision, cpu.radam, False)
        settings = {}  # (precision, radam, compiled) -> row; one row a setting (bf16 may resolve to fp32)
        for key, name in ((("fp32", "foreach", False), "TorchRL fp32"),
                          ((preset_precision, "foreach", False), f"{preset_precision}, foreach RAdam"),
                          (preset, f"cpu preset ({preset_precision}, {cpu.radam} RAdam)")):
            settings.setdefault(key, name)
        if curiosity is None:  # the encoder is frozen: the preset compiles it
            settings[(preset_precision, cpu.radam, True)] = "cpu preset, frozen encoder compiled"
        stage = "pretrain" if curiosity is not None else "finetune"
        for (precision, radam, compiled), name in settings.items():
            ours = CuriosityDDPG(*copy.deepcopy((modules, curiosity)), stage=stage, precision=precision, radam=radam,
                                 compile_frozen_encoder=compiled)
            updates[name] = (ours, batch, precision)
        for update, data, _ in updates.values():
            for _ in range(WARMUP):
                update(data)
        eager = {key[:2]: name for key, name in settings.items() if not key[2]}
        flops = {"plain PyTorch fp32": update_flops(plain, plain_batch(batch))}
        for (precision, radam, compiled), name in settings.items():
            # the compiled encoder computes what the eager one does (a dispatch mode cannot count inside it)
            flops[name] = update_flops(*updates[eager[(precision, radam)] if compiled else name][:2])
        rates = {name: [] for name in updates}
        for _ in range(args.repeats):
            for name, dtype in dtypes.items():
                matmul[name].append(matmul_rate(dtype, args.device, args.matmul_size))
            for name, (update, data, _) in updates.items():
                rates[name].append(_rate(update, data, args.updates))
        base = max(rates["plain PyTorch fp32"])
        measured += [(f"{name}, {agent}", max(r), flops[name], updates[name][2], base) for name, r in rates.items()]
        if cls is ISCMLoss:
            profiled = updates[settings[preset]][:2]
    peak = {name: max(rates) for name, rates in matmul.items()}
    rows = [[name, f"{rate:.2f}", f"{1000 / rate:.0f}", f"{flops / 1e9:.1f}", f"{flops / 1e9 * rate:.0f}",
             f"{flops / 1e9 * rate / peak[precision]:.0%} of {precision}", f"{rate / base:.2f}x"]
            for name, rate, flops, precision, base in measured]
    print_table(f"encoder {args.encoder}, hidden {args.hidden}, batch {args.batch}, device {args.device}, "
                f"{torch.get_num_threads()} threads, best of {args.repeats} x {args.updates} updates; "
                f"matmul {args.matmul_size}x{args.matmul_size}, best of its {len(next(iter(matmul.values())))} "
                "timings beside the rows: "
                + ", ".join(f"{name} {rate:.0f} GFLOP/s (lowest {min(matmul[name]):.0f})"
                            for name, rate in peak.items()),
                ["update", "updates/s", "ms/update", "GFLOP/update", "GFLOP/s", "of matmul rate", "vs plain fp32"],
                rows)
    print()
    print_table(f"cpu preset ISCM+DDPG update ({preset_precision}, {cpu.radam} RAdam), encoder {args.encoder}, "
                f"hidden {args.hidden}, batch {args.batch}: the ten ATen kernels with the most CPU self time, "
                f"{args.updates} updates profiled",
                ["kernel", "ms/update", "calls/update", "share of kernel time"], top_kernels(*profiled, args.updates))
    print()
    products, summary = product_rates(*profiled, args.repeats, peak)
    print_table(f"the same update's matrix products, each timed alone: {summary}",
                ["product", "calls/update", "ms/update", "GFLOP/s", "of matmul rate"], products)


if __name__ == "__main__":
    main()
