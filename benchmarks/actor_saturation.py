"""How fast the reference's actor runs to its bounds against a critic that has not learned yet.

Usage: ``python benchmarks/actor_saturation.py [--updates 600] [--seed 0]``

The pre-trained agents' actions saturate within a few hundred updates (docs/results_notes.md). This
isolates the actor's side of it: the cpu preset's actor and twin critic, freshly initialised as the
trainer does, on a fixed batch of 128 real observations (pixels of ``PushOutThree-v1`` under uniform
random actions, through a fresh ``lite`` encoder); the critic is held fixed, the actor takes the
reference's steps on ``-min(Q1, Q2)`` at its action plus the smoothing noise (std 0.2, clip 0.3). One
row an optimizer. Per row:

- agreement: for each action component the fraction of the batch whose dQ/da has the batch's
  majority sign, averaged over components, at the first update (1.0: one sign for every sample);
- |pre-tanh| at updates 0, 100 and 300: the mean size of the actor's output before its tanh;
- step: the mean size of one update's change of the last layer's weights, in units of the learning
  rate, over the first 100 updates;
- saturated at: the first update at which 90% of the action components are within 0.05 of a bound.

The critic of a real run learns meanwhile; here it does not, so the row says how far the actor goes
on the action gradient of an untrained critic alone.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import torch

import iscm_torchrl.tasks  # noqa: F401
from iscm_torchrl.networks import SmoothingNoise, make_agent_modules
from iscm_torchrl.objectives.radam import FusedRAdam

from _report import print_table

SATURATED = 0.95


def observations(n: int, seed: int) -> torch.Tensor:
    """``n`` stacked-frame observations [n, 9, 84, 84] uint8 of PushOutThree-v1 under random actions."""
    env = gym.make("PushOutThree-v1", obs_mode="rgb", sensor_configs=dict(width=84, height=84))
    obs, _ = env.reset(seed=seed)
    g = torch.Generator().manual_seed(seed)
    frames = [obs["sensor_data"]["base_camera"]["rgb"][0]] * 3
    out = []
    for _ in range(n):
        obs, *_ = env.step(torch.rand(4, generator=g) * 2 - 1)
        frames = frames[1:] + [obs["sensor_data"]["base_camera"]["rgb"][0]]
        out.append(torch.cat([f.permute(2, 0, 1) for f in frames]))
    env.close()
    return torch.stack(out)


def run(optimizer: str, lr: float, pixels: torch.Tensor, updates: int, seed: int) -> list[str]:
    torch.manual_seed(seed)
    m = make_agent_modules(4, "lite", hidden=1024)
    with torch.no_grad():
        features = m.encoder.module(pixels)
    actor, critic = m.actor.module, m.critic.module
    critic.requires_grad_(False)
    opt = {"RAdam": FusedRAdam, "Adam": torch.optim.Adam}[optimizer](actor.parameters(), lr=lr)
    noise = SmoothingNoise(0.2, 0.3, generator=torch.Generator().manual_seed(seed))
    last = actor.policy[-1].weight
    pre, steps, saturated_at, agreement = {}, [], None, None
    for t in range(updates + 1):
        with torch.no_grad():
            z = actor.policy(actor.trunk(features))
            if t in (0, 100, 300):
                pre[t] = z.abs().mean().item()
            if saturated_at is None and (z.tanh().abs() > SATURATED).float().mean() >= 0.9:
                saturated_at = t
        if t == updates:
            break
        action = noise(actor(features))
        if agreement is None:
            a = action.detach().requires_grad_(True)
            (grad,) = torch.autograd.grad(critic(features, a)[0].sum(), a)
            positive = (grad > 0).float().mean(0)
            agreement = torch.maximum(positive, 1 - positive).mean().item()
        loss = -critic(features, action)[0].mean()
        before = last.detach().clone()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if t < 100:
            steps.append(((last.detach() - before).abs().mean() / lr).item())
    fmt = lambda k: f"{pre[k]:.2f}" if k in pre else "-"  # noqa: E731
    return [optimizer, f"{lr:g}", f"{agreement:.2f}", fmt(0), fmt(100), fmt(300),
            f"{sum(steps) / len(steps):.2f}", str(saturated_at) if saturated_at is not None else f"> {updates}"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=600)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    pixels = observations(128, args.seed)
    rows = [run(o, lr, pixels, args.updates, args.seed) for o, lr in
            (("RAdam", 1e-4), ("Adam", 1e-4), ("RAdam", 1e-3), ("RAdam", 1e-5))]
    print_table(f"actor alone against a fresh, fixed critic; 128 real observations; seed {args.seed}",
                ["optimizer", "lr", "dQ/da agreement", "|pre-tanh| 0", "|pre-tanh| 100", "|pre-tanh| 300",
                 "step / lr", "saturated at (update)"], rows)


if __name__ == "__main__":
    main()
