"""Contact impulses for any ManiSkill task: hook a :class:`ContactImpulseRecorder` onto an env.

The PushOut tasks record impulses themselves. For a stock task (``PushCube-v1``, ...) call
:func:`attach_contact_impulses` once after ``gym.make``: it hooks the recorder into that env
instance's substep loop and adds the impulse entries to its ``info`` (and so to the TorchRL env's
keys), e.g.::

    env = gym.make("PushCube-v1", obs_mode="rgb", sensor_configs=dict(width=84, height=84))
    attach_contact_impulses(env, [env.unwrapped.obj], ["wood"])
"""

from __future__ import annotations

from typing import Sequence

import gymnasium as gym
from mani_skill.utils.structs import Actor

from .contact_impulses import ContactImpulseRecorder

__all__ = ["attach_contact_impulses"]


def attach_contact_impulses(env: gym.Env, objects: Sequence[Actor], materials: Sequence[str], *,
                            surfaces: Sequence[Actor] | None = None,
                            mic_position: Sequence[float] = (0.0, 0.0, 0.8)) -> ContactImpulseRecorder:
    """Record per-substep impulses on ``objects`` (dynamic actors) of a built ManiSkill env.

    Args:
        env: a ManiSkill env (possibly gymnasium-wrapped); its scene must not be rebuilt later
            (no ``reconfigure`` resets), since the recorder holds the actors.
        objects: the sounding objects, in the order of the cube axis of the impulse keys.
        materials: their material names (:mod:`iscm_torchrl.materials`).
        surfaces: actors counted as the table partner; default every static or kinematic actor.
        mic_position: microphone position (m, world frame).
    """
    base = env.unwrapped
    if surfaces is None:
        surfaces = [a for a in base.scene.actors.values()
                    if a.px_body_type in ("static", "kinematic") and a not in objects]
    links = base.agent.robot.links if getattr(base, "agent", None) is not None else []
    recorder = ContactImpulseRecorder(base.scene, objects, surfaces, links, substeps=base._sim_steps_per_control,
                                      materials=materials, mic_position=mic_position)
    before_control, after_substep = base._before_control_step, base._after_simulation_step
    after_control, evaluate, initialize = base._after_control_step, base.evaluate, base._initialize_episode

    def _before_control_step():
        before_control()
        recorder.begin_step()

    def _after_simulation_step():
        after_substep()
        recorder.record_substep()

    def _after_control_step():
        after_control()
        recorder.finish_step()

    def _initialize_episode(env_idx, options):
        initialize(env_idx, options)
        recorder.reset(env_idx)

    # Instance attributes shadow the class's hooks for this env only.
    base._before_control_step = _before_control_step
    base._after_simulation_step = _after_simulation_step
    base._after_control_step = _after_control_step
    base._initialize_episode = _initialize_episode
    base.evaluate = lambda: {**evaluate(), **recorder.info()}
    base.contact_impulses = recorder
    return recorder
