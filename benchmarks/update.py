"""Updates per second of ICM+DDPG and ISCM+DDPG: our TorchRL composition against plain PyTorch.

Usage: ``python benchmarks/update.py [--batch 256] [--updates 6] [--encoder lite] [--device cpu]
[--compile]`` (on a GPU: ``--encoder paper --batch 1024 --device cuda --compile``).

Both sides use the same ``nn.Module`` networks (:mod:`iscm_torchrl.networks`, the curiosity
models) and the same losses; the plain side (below, no TorchRL and no TensorDict) writes the
update by hand: augment, encode once with gradient, curiosity losses and reward, TD(0) target
from the online encoder's next features and the target critic, critic and actor losses (critic
parameters detached in the actor loss), one RAdam step on the sum, soft update. Prints a table;
the target is a ratio of at least 0.9 (TorchRL's composition costing under 10%). ``--compile``
adds rows where both sides' networks are wrapped by ``torch.compile`` (the update's Python stays
eager on both sides, so the ratio still compares the compositions).
"""

from __future__ import annotations

import argparse
import copy
import time

import torch
from tensordict import TensorDict
from torch.func import functional_call

from iscm_torchrl.networks import RandomShift, make_agent_modules
from iscm_torchrl.objectives import CuriosityDDPG, ICMLoss, ISCMLoss

from _report import print_table

A = 4


def make_batch(b: int, seed: int = 0, device: str = "cpu") -> TensorDict:
    g = torch.Generator().manual_seed(seed)
    px = lambda: torch.randint(0, 256, (b, 9, 84, 84), generator=g, dtype=torch.uint8)  # noqa: E731
    return TensorDict({"pixels": px(), "action": torch.rand(b, A, generator=g) * 2 - 1,
                       "sound_event": torch.rand(b, 3, generator=g) < 0.3,
                       ("next", "pixels"): px(), ("next", "reward"): torch.randn(b, 1, generator=g),
                       ("next", "done"): torch.zeros(b, 1, dtype=torch.bool),
                       ("next", "terminated"): torch.zeros(b, 1, dtype=torch.bool),
                       "steps_to_next_obs": torch.full((b, 1), 2)}, batch_size=[b]).to(device)


class PlainUpdate:
    """The same update in plain PyTorch."""

    def __init__(self, encoder, actor, critic, curiosity, gamma=0.99, tau=0.01, lr=1e-4):
        self.encoder, self.actor, self.critic, self.cur = encoder, actor, critic, curiosity
        self.critic_target = copy.deepcopy(critic).requires_grad_(False)
        self.gamma, self.tau = gamma, tau
        self.shift = RandomShift(4)
        self.gen = torch.Generator(device=next(encoder.parameters()).device).manual_seed(0)
        params = [*encoder.parameters(), *actor.parameters(), *critic.parameters(), *curiosity.parameters()]
        self.opt = torch.optim.RAdam([p for p in params if p.requires_grad], lr=lr)

    def __call__(self, batch: TensorDict) -> None:
        obs = self.shift(batch["pixels"], self.gen)
        next_obs = self.shift(batch["next", "pixels"], self.gen)
        a = batch["action"]
        with torch.no_grad():
            h2 = self.encoder(next_obs)
        h = self.encoder(obs)
        cur = self.cur
        pred_next = cur.forward_model(torch.cat([h, a], -1))
        l_f = (pred_next - h2).square().mean(-1)
        l_i = (torch.tanh(cur.inverse_model(torch.cat([h, h2], -1))) - a).square().mean(-1)
        l_d = cur.beta * l_f + (1 - cur.beta) * l_i
        if isinstance(cur, ISCMLoss):
            y = batch["sound_event"].any(-1).float()
            logp = torch.log_softmax(cur.crossmodal(h), -1)
            l_c = -(cur.omega * y * logp[:, 1] + (1 - y) * logp[:, 0])
            reward = cur.lam * torch.log(l_c + cur.eps) + (1 - cur.lam) * torch.log(l_d + cur.eps)
            curiosity_loss = (1 - cur.alpha) * l_d.mean() + cur.alpha * l_c.mean()
        else:
            reward = torch.log(l_d + cur.eps)
            curiosity_loss = l_d.mean()
        with torch.no_grad():
            next_q = self.critic_target(h2, self.actor(h2)).squeeze(-1)
            not_done = 1.0 - batch["next", "terminated"].float().squeeze(-1)
            discount = self.gamma ** batch["steps_to_next_obs"].squeeze(-1)
            target = reward.detach() + discount * not_done * next_q
        critic_loss = (self.critic(h, a).squeeze(-1) - target).square().mean()
        hd = h.detach()
        frozen = {k: v.detach() for k, v in self.critic.named_parameters()}
        actor_loss = -functional_call(self.critic, frozen, (hd, self.actor(hd))).mean()
        loss = critic_loss + actor_loss + curiosity_loss
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        with torch.no_grad():
            torch._foreach_lerp_(list(self.critic_target.parameters()), list(self.critic.parameters()), self.tau)


def _rate(update, batch, n: int) -> float:
    update(batch)  # warm-up (and compilation)
    _sync(batch.device)
    t = time.perf_counter()
    for _ in range(n):
        update(batch)
    _sync(batch.device)
    return n / (time.perf_counter() - t)


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def _compiled(module: torch.nn.Module) -> torch.nn.Module:
    """``module`` with its forward compiled in place (parameters and state dict unchanged)."""
    module.compile()
    return module


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--updates", type=int, default=6)
    parser.add_argument("--encoder", default="lite", choices=["lite", "paper"])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--compile", action="store_true", help="add rows with torch.compile'd networks")
    args = parser.parse_args()
    batch = make_batch(args.batch, device=args.device)
    rows = []
    for compiled in (False, True) if args.compile else (False,):
        for name in ("ICM+DDPG", "ISCM+DDPG"):
            torch.manual_seed(0)
            modules = make_agent_modules(A, args.encoder)
            cls = ISCMLoss if name.startswith("ISCM") else ICMLoss
            curiosity = cls(modules.feature_dim, A)
            for m in (modules.encoder, modules.actor, modules.value, curiosity):
                m.to(args.device)
            plain_modules = copy.deepcopy((modules, curiosity))
            m, c = plain_modules
            nets = [modules.encoder.encoder, modules.actor.module, modules.value[1].module,
                    m.encoder.encoder, m.actor.module, m.value[1].module]
            if compiled:
                for net in nets:
                    _compiled(net)
            ours = CuriosityDDPG(modules, curiosity)
            plain = PlainUpdate(m.encoder.encoder, m.actor.module, m.value[1].module, c)
            r_ours, r_plain = [], []
            for _ in range(args.repeats):  # interleaved, so both see the same machine state
                r_plain.append(_rate(plain, batch, args.updates))
                r_ours.append(_rate(ours, batch, args.updates))
            rows.append((name + (", compiled" if compiled else ""), max(r_ours), max(r_plain)))
    print_table(f"encoder {args.encoder}, batch {args.batch}, device {args.device}",
                ["update", "TorchRL (updates/s)", "plain PyTorch (updates/s)", "ratio"],
                [[name, f"{o:.2f}", f"{p:.2f}", f"{o / p:.2f}"] for name, o, p in rows])


if __name__ == "__main__":
    main()
