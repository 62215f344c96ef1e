"""What a pre-trained curiosity model rewards: its intrinsic reward on episodes of several behaviours.

``python -m iscm_torchrl.probe run=runs/study/study/iscm/seed0`` loads the run's pre-training
checkpoint (``pretrain_final.pt``: encoder, actor, critic and the curiosity models), runs
``episodes`` episodes of each behaviour on the run's pre-training task with sound on, and prints a
markdown table, one row a behaviour:

- ``policy``: the pre-trained actor with its acting noise (std 0.2), what pre-training collected (the
  control ``icm_random``'s pre-training acted at random instead);
- ``random``: uniform random actions, what the first ``init_random_frames`` collected;
- ``scripted``: :func:`~iscm_torchrl.tasks.scripted.scripted_push_actions`, pushing every cube out.

Each episode's transitions ``(o_t, a_t, o_{t+n})`` (``n`` the run's ``n_step``) are augmented and
encoded as an update does, and the columns are means over them: the dynamics term of the reward
(``icm_scale * log(d_F + 1)`` under the code's objective), on the steps with and without sound, the
crossmodal error ``L_C`` of each episode's transitions as one batch and the crossmodal reward it gives,
the total reward, the critic's ``min(Q1, Q2)`` at the actions taken, the fraction of the actor's
deterministic action components within 0.05 of a bound, and their mean ``tanh'`` (``1 - a**2`` of the
actor's tanh output ``a``: the factor by which the critic's action gradient reaches the actor's
weights; near 0 the actor cannot leave its bounds, whatever the critic learns). The models run in
eval mode (no dropout), so the numbers are the models' and not a dropout mask's. If ``policy`` earns
less than the behaviours that touch the cubes while the critic's Q hardly differs, the policy is not
where its reward is highest: an exploration failure, not a reward that prefers the policy's
behaviour.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import TYPE_CHECKING

import torch
from omegaconf import DictConfig, OmegaConf

from iscm_torchrl.configs.upgrade import upgrade
from iscm_torchrl.trainer import checkpoint
from iscm_torchrl.trainer.config_check import ConfigError

if TYPE_CHECKING:  # for the annotations only: tensordict loads torch's compiler stack (2 s)
    from tensordict import TensorDictBase

BEHAVIOURS = ("policy", "random", "scripted")


def pretrained_models(run: Path, env):
    """The run's pre-trained :class:`~iscm_torchrl.objectives.CuriosityDDPG` (networks and curiosity
    models of its final pre-training checkpoint) for ``env``'s pixels and actions."""
    from iscm_torchrl.networks import make_agent_modules
    from iscm_torchrl.objectives import CuriosityDDPG
    from iscm_torchrl.trainer.build import build_curiosity

    cfg = upgrade(OmegaConf.load(run / "config.yaml"))
    action_dim = env.action_spec.shape[-1]
    modules = make_agent_modules(action_dim, cfg.preset.encoder, in_channels=env.observation_spec["pixels"].shape[-3],
                                 hidden=cfg.preset.hidden)
    updater = CuriosityDDPG(modules, build_curiosity(cfg, modules.feature_dim, action_dim), stage="pretrain",
                            encoder_loss="curiosity", target_critic=copy.deepcopy(modules.critic))
    updater.load_state_dict(checkpoint.load(run / "checkpoints" / "pretrain_final.pt")["updater"])
    return updater.eval()


def episode(env, behaviour: str, updater, generator: torch.Generator) -> TensorDictBase:
    """One episode of ``behaviour``: per step [T] the pixels, action, spectrogram, next pixels and the
    actor's deterministic action ``policy_action``."""
    from torchrl.envs.utils import step_mdp

    from iscm_torchrl.networks import exploration_noise
    from iscm_torchrl.tasks.scripted import scripted_push_actions

    modules = updater.modules
    td = env.reset()
    plan = scripted_push_actions(env.base_env.maniskill_env.unwrapped) if behaviour == "scripted" else None
    steps = []
    for t in range(env.max_episode_steps):
        with torch.no_grad():
            mean = modules.actor.module(modules.encoder.module(td["pixels"]))
        if behaviour == "policy":
            action = exploration_noise(mean, generator=generator)
        elif behaviour == "random":
            action = torch.rand(mean.shape, generator=generator) * 2 - 1
        else:
            action = plan[min(t, len(plan) - 1)]
        td["action"] = action
        td = env.step(td)
        steps.append(td.select("pixels", "action", "spectrogram", ("next", "pixels")).set("policy_action", mean))
        td = step_mdp(td)
        if td["done"].any():
            break
    return torch.cat(steps)


def n_step_batch(steps: TensorDictBase, n: int) -> TensorDictBase:
    """Transitions ``(o_t, a_t, o_{t+n})`` [T - n + 1] of an episode's steps [T]."""
    batch = steps[: len(steps) - n + 1].clone()
    batch.set(("next", "pixels"), steps[n - 1:].get(("next", "pixels")))
    return batch


@torch.no_grad()
def reward_terms(updater, batch: TensorDictBase) -> dict[str, torch.Tensor]:
    """The reward's terms on ``batch``: per transition [B] ``dynamics``, ``crossmodal``, ``q`` and
    ``sound`` (bool), and the batch's ``l_c`` [] (NaN without a crossmodal model)."""
    from iscm_torchrl.objectives import ISCMLoss, sound_label

    cur = updater.curiosity
    td = updater.encode(batch)
    dynamics = cur.dynamics_reward(*cur.dynamics_errors(td))
    if isinstance(cur, ISCMLoss):
        l_c = cur.crossmodal_error(td["features"], cur.crossmodal_target(td))
        crossmodal, l_c = cur.crossmodal_reward(l_c, len(batch)), l_c.mean()
    else:
        crossmodal, l_c = torch.zeros_like(dynamics), dynamics.new_tensor(float("nan"))
    q, _ = updater.modules.critic.module(td["features"], td["action"])
    return {"dynamics": dynamics, "crossmodal": crossmodal, "q": q.squeeze(-1),
            "sound": sound_label(td["spectrogram"]).bool(), "l_c": l_c}


def action_depth(action: torch.Tensor) -> tuple[float, float]:
    """Of the actor's tanh outputs ``action`` (any shape, in [-1, 1]): the fraction of components within
    0.05 of a bound, and their mean ``tanh' = 1 - action**2`` (what scales the critic's gradient there)."""
    from iscm_torchrl.objectives.update import SATURATION

    return (action.abs() > SATURATION).float().mean().item(), (1 - action.square()).mean().item()


def probe(run: Path, episodes: int, seed: int) -> list[dict[str, float]]:
    """One row a behaviour of :data:`BEHAVIOURS` (see the module docstring)."""
    from iscm_torchrl.trainer.build import build_env

    cfg = upgrade(OmegaConf.load(run / "config.yaml"))
    env = build_env(cfg, cfg.task, sound=True, seed=seed)
    updater = pretrained_models(run, env)
    updater.generator.manual_seed(seed)
    generator = torch.Generator().manual_seed(seed)
    rows = []
    for behaviour in BEHAVIOURS:
        terms, actions = [], []
        for _ in range(episodes):
            steps = episode(env, behaviour, updater, generator)
            terms.append(reward_terms(updater, n_step_batch(steps, int(cfg.preset.n_step))))
            actions.append(steps["policy_action"].flatten())
        cat = {k: torch.cat([t[k] for t in terms]) for k in ("dynamics", "crossmodal", "q", "sound")}
        sound = cat["sound"]
        saturation, tanh_grad = action_depth(torch.cat(actions))
        rows.append({"behaviour": behaviour, "transitions": len(sound), "sound": int(sound.sum()),
                     "dynamics": cat["dynamics"].mean().item(),
                     "dynamics_sound": cat["dynamics"][sound].mean().item() if sound.any() else float("nan"),
                     "dynamics_silent": cat["dynamics"][~sound].mean().item() if (~sound).any() else float("nan"),
                     "l_c": torch.stack([t["l_c"] for t in terms]).mean().item(),
                     "crossmodal": cat["crossmodal"].mean().item(),
                     "reward": (cat["dynamics"] + cat["crossmodal"]).mean().item(),
                     "q": cat["q"].mean().item(), "saturation": saturation, "tanh_grad": tanh_grad})
    env.close()
    return rows


def table(rows: list[dict[str, float]]) -> str:
    """The rows as a markdown table."""
    head = ("| behaviour | transitions | with sound | dynamics reward | on sound | on silence | L_C | "
            "crossmodal reward | reward | Q | policy saturation | policy tanh' |")
    lines = [head, "|" + "---|" * head.count(" | ") + "---|"]
    for r in rows:
        lines.append(f"| {r['behaviour']} | {r['transitions']} | {r['sound']} | {r['dynamics']:.3f} | "
                     f"{r['dynamics_sound']:.3f} | {r['dynamics_silent']:.3f} | {r['l_c']:.3f} | "
                     f"{r['crossmodal']:.3f} | {r['reward']:.3f} | {r['q']:.2f} | {r['saturation']:.2f} | "
                     f"{r['tanh_grad']:.1e} |")
    return "\n".join(lines)


def run_probe(cfg: DictConfig) -> None:
    """``python -m iscm_torchrl.probe``: check ``cfg`` (configs/probe.yaml; a bad value raises
    ConfigError naming it; the ranges, hydra_command's), then run and print what was done."""
    run = Path(cfg.run) if cfg.run else None
    if run is None or not (run / "config.yaml").exists():
        raise ConfigError(f"run={cfg.run} is not a run directory (no config.yaml); pass run=<dir> of a trainer run")
    if OmegaConf.load(run / "config.yaml").agent.curiosity == "none":
        raise ConfigError(f"run={cfg.run} has no curiosity model to probe (agent without pre-training); "
                          "pass a run of agent=icm, iscm or iscm_reg")
    final = run / "checkpoints" / "pretrain_final.pt"
    if not final.exists():
        raise ConfigError(f"run={cfg.run} has no finished pre-training (checkpoints/pretrain_final.pt)")
    try:
        state = torch.load(final, map_location="cpu", weights_only=False, mmap=True)
    except Exception as e:
        raise ConfigError(f"run={cfg.run}: checkpoints/pretrain_final.pt is not a checkpoint of this trainer "
                          f"({type(e).__name__})") from None
    if "updater" not in state:
        raise ConfigError(f"run={cfg.run}'s pre-training was restored from an export (pretrained.pt: no curiosity "
                          "models); probe a run whose pre-training ran on this machine")
    print(table(probe(run, int(cfg.episodes), int(cfg.seed))))
