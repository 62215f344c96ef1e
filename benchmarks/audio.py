"""Cost of the sound transforms (ImpactAudio, Spectrogram, SoundEvent) per env step.

Usage: ``python benchmarks/audio.py [--steps 300] [--batch 1024]``

Rows, all from one run:
- the env step itself (PushOutThree-v1, rgb 84x84 + impulses, TorchRL env, no sound), random
  actions: the reference, as in ``benchmarks/env.py``;
- the three transforms on 1 env as ``TransformedEnv`` runs them (``Compose._step``), on the
  impulses of recorded PushOut steps: random-action episodes (mostly silence, as early
  pre-training), scripted-pusher episodes (an impact or a ring-out in about half the steps), and
  steps that all hold an impact (the worst case);
- the three transforms on ``--batch`` envs at once (synthetic impulses: an impact in 10% of the
  (env, cube) pairs each step, scraping in 20%): env-steps/s.
With CUDA, the batched row is repeated on the GPU with 4,096 envs.
"""

from __future__ import annotations

import argparse
import time

import torch
from tensordict import TensorDict
from torchrl.envs import Compose

from iscm_torchrl.envs import make_env
from iscm_torchrl.tasks.scripted import scripted_policy
from iscm_torchrl.transforms import IMPULSE_KEYS, sound_transforms

from _report import print_table


def _per_call(fn, repeats: int) -> float:
    fn()
    t = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - t) / repeats


def _transforms_cost(steps: list[TensorDict]) -> float:
    """Seconds per step of the three transforms over ``steps`` (one env each), as TransformedEnv
    calls them: ``Compose._step(tensordict, next_tensordict)``."""
    compose = Compose(*sound_transforms())
    empty = TensorDict(batch_size=[1])
    for td in steps[:50]:  # warm-up
        compose._step(empty, td.clone(False))
    nexts = [td.clone(False) for td in steps]
    t = time.perf_counter()
    for td in nexts:
        compose._step(empty, td)
    return (time.perf_counter() - t) / len(steps)


def _synthetic(n: int, device: str, gen: torch.Generator) -> TensorDict:
    c, s = 3, 5
    hit = torch.rand(n, c, s, generator=gen, device=device) < 0.02  # ~10% of (env, cube) pairs a step
    return TensorDict(dict(
        impact_impulse=hit * torch.rand(n, c, s, generator=gen, device=device),
        impact_partner=hit.long(),
        scrape=(torch.rand(n, c, 1, generator=gen, device=device) < 0.2) * 20.0 * torch.ones(n, c, s, device=device),
        material_id=torch.arange(c, device=device).expand(n, c),
        mic_distance=torch.full((n, c), 0.8, device=device)), batch_size=[n])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--batch", type=int, default=1024)
    args = parser.parse_args()

    env = make_env("push_out_three", sound=False, frame_stack=1, seed=0)

    def record(td) -> list[TensorDict]:
        return list(td["next"][0].select(*IMPULSE_KEYS).unsqueeze(1).unbind(0))

    scripted: list[TensorDict] = []
    while len(scripted) < args.steps:
        td = env.reset()
        policy = scripted_policy(env.maniskill_env)
        scripted += record(env.rollout(policy.num_steps, policy, auto_reset=False, tensordict=td))
    actions = iter(torch.rand(args.steps + 1, 1, 4) * 2 - 1)

    def random_policy(td):
        return td.set("action", next(actions))

    env.reset()
    t = time.perf_counter()
    randomly = record(env.rollout(args.steps, random_policy, break_when_any_done=False))
    env_step = (time.perf_counter() - t) / args.steps
    env.close()

    rows = [("env step (TorchRL env, rgb 84x84 + impulses), random actions", "cpu x1", env_step, None)]
    scripted = scripted[: args.steps]
    loud = [td for td in scripted if td["impact_impulse"].any()]
    for name, steps in (("random-action episodes", randomly), ("scripted-pusher episodes", scripted),
                        ("every step an impact", (loud * (args.steps // max(len(loud), 1) + 1))[: args.steps])):
        hits = sum(bool(td["impact_impulse"].any()) for td in steps)
        cost = _transforms_cost(steps)
        rows.append((f"sound transforms, {name} ({hits}/{len(steps)} steps with an impact)", "cpu x1",
                     cost, cost / env_step))
    gen = torch.Generator().manual_seed(0)
    batches = [("cpu", args.batch)] + ([("cuda", 4096)] if torch.cuda.is_available() else [])
    for device, n in batches:
        transforms = [tr.to(device) for tr in sound_transforms()]
        g = gen if device == "cpu" else torch.Generator(device=device).manual_seed(0)
        data = [_synthetic(n, device, g) for _ in range(8)]
        i = iter(range(10**9))

        compose = Compose(*transforms)
        empty = TensorDict(batch_size=[n], device=device)

        def call():
            compose._step(empty, data[next(i) % len(data)].clone(False))
            if device == "cuda":
                torch.cuda.synchronize()

        rows.append((f"sound transforms, {n} envs batched", f"{device} x{n}", _per_call(call, 20) / n, None))

    print_table("", ["what", "where", "time per env step", "env-steps/s", "share of the env step"],
                [[name, where, f"{sec * 1e6:,.1f} us", f"{1 / sec:,.0f}", "" if share is None else f"{100 * share:.1f}%"]
                 for name, where, sec, share in rows], numeric_from=2)


if __name__ == "__main__":
    main()
