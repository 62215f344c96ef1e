"""Cost of the sound transforms (ImpactAudio, Spectrogram, SoundEvent) per env step.

Usage: ``python benchmarks/audio.py [--steps 300] [--repeats 3] [--batch 1024]``

Rows, all from one run:
- the env step itself (PushOutThree-v1, rgb 84x84 + impulses, TorchRL env, no sound), random
  actions: the reference, as in ``benchmarks/env.py``;
- in the env: the time spent inside the three transforms (``Compose._step`` as ``TransformedEnv``
  calls it) while a live env with sound steps, with random actions (mostly silence, as early
  pre-training) and with the scripted pusher (an impact or a ring-out in about half the steps).
  This is what a user pays: the env step between two calls evicts the transforms' code and data
  from the CPU caches, so every call starts cold;
- replayed: the same transforms called back to back on the impulses recorded from those episodes
  (warm caches), and on steps that all hold an impact; the difference to the rows above is the
  cold-cache cost;
- the three transforms on ``--batch`` envs at once (synthetic impulses: an impact in 10% of the
  (env, cube) pairs each step, scraping in 20%): env-steps/s.
Each 1-env row is the median of ``--repeats`` runs. With CUDA, the batched row is repeated on the
GPU with 4,096 envs.
"""

from __future__ import annotations

import argparse
import statistics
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


def _random_policy(env, steps: int):
    """Uniform random actions (seeded), drawn before timing."""
    actions = iter(torch.rand(steps, *env.action_spec.shape, generator=torch.Generator().manual_seed(0)) * 2 - 1)
    return lambda td: td.set("action", next(actions))


def _episodes(env, steps: int, scripted: bool) -> TensorDict:
    """``steps`` steps of ``env`` (random or scripted-pusher episodes), stacked [1, steps]."""
    if not scripted:
        env.reset()
        return env.rollout(steps, _random_policy(env, steps), break_when_any_done=False)
    parts, done = [], 0
    while done < steps:
        td = env.reset()
        policy = scripted_policy(env.maniskill_env)
        parts.append(env.rollout(min(policy.num_steps, steps - done), policy, auto_reset=False, tensordict=td))
        done += parts[-1].shape[-1]
    return torch.cat(parts, -1)


class _Timed:
    """Wraps a Compose's ``_step`` and sums the seconds spent inside it."""

    def __init__(self, compose: Compose):
        self.seconds, self._step = 0.0, compose._step
        compose._step = self

    def __call__(self, tensordict, next_tensordict):
        t = time.perf_counter()
        out = self._step(tensordict, next_tensordict)
        self.seconds += time.perf_counter() - t
        return out


def _in_env(env, steps: int, scripted: bool) -> tuple[float, TensorDict]:
    """Seconds per step inside the sound transforms of a live ``env``, and the steps' data."""
    timer = _Timed(env.transform)
    try:
        _episodes(env, 20, scripted)  # warm-up
        timer.seconds = 0.0
        td = _episodes(env, steps, scripted)
    finally:
        del env.transform._step  # the class's method again
    return timer.seconds / steps, td


def _replayed(steps: list[TensorDict]) -> float:
    """Seconds per step of the three transforms called back to back on recorded ``steps`` (one env
    each), as TransformedEnv calls them: ``Compose._step(tensordict, next_tensordict)``."""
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


def _counts(td: TensorDict) -> str:
    """How many of the steps in ``td`` hold an impact, a scraping contact and a sound event."""
    def steps(key):
        return int((td["next", key].flatten(2).amax(-1) > 0).sum())

    return (f"of {td.shape[-1]} steps: {steps('impact_impulse')} with an impact, {steps('scrape')} with a "
            f"scraping contact, {steps('sound_event')} with a sound event; last run")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--batch", type=int, default=1024)
    args = parser.parse_args()

    plain = make_env("push_out_three", sound=False, frame_stack=1, seed=0)
    loud = make_env("push_out_three", sound=True, frame_stack=1, seed=0)
    env_steps, costs, recorded = [], {False: [], True: []}, {}
    for _ in range(args.repeats):  # interleaved, so that a slow phase of the machine hits all rows
        t = time.perf_counter()
        _episodes(plain, args.steps, scripted=False)
        env_steps.append((time.perf_counter() - t) / args.steps)
        for scripted in (False, True):
            cost, recorded[scripted] = _in_env(loud, args.steps, scripted)
            costs[scripted].append(cost)
    plain.close()
    loud.close()
    env_step = statistics.median(env_steps)

    def row(name, where, sec):
        return name, where, sec, sec / env_step

    rows = [("env step (TorchRL env, rgb 84x84 + impulses, no sound), random actions", "cpu x1", env_step, None)]
    names = {False: "random-action episodes", True: "scripted-pusher episodes"}
    for scripted in (False, True):
        rows.append(row(f"in the env, {names[scripted]} ({_counts(recorded[scripted])})",
                        "cpu x1", statistics.median(costs[scripted])))
    for scripted in (False, True):
        steps = list(recorded[scripted]["next"][0].select(*IMPULSE_KEYS).unsqueeze(1).unbind(0))
        rows.append(row(f"replayed, {names[scripted]}", "cpu x1",
                        statistics.median(_replayed(steps) for _ in range(args.repeats))))
    steps = list(recorded[True]["next"][0].select(*IMPULSE_KEYS).unsqueeze(1).unbind(0))
    impacts = [td for td in steps if td["impact_impulse"].any()]
    impacts = (impacts * (args.steps // max(len(impacts), 1) + 1))[: args.steps]
    rows.append(row(f"replayed, every step an impact ({len(impacts)}/{len(impacts)})", "cpu x1",
                    statistics.median(_replayed(impacts) for _ in range(args.repeats))))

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
                [[name, where, f"{sec * 1e6:,.1f} us", f"{1 / sec:,.0f}",
                  "" if share is None else f"{100 * share:.1f}%"]
                 for name, where, sec, share in rows], numeric_from=2)


if __name__ == "__main__":
    main()
