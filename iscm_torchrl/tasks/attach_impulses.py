"""Contact impulses for any ManiSkill task: hook a :class:`ContactImpulseRecorder` onto an env.

The PushOut tasks record impulses themselves. For a stock task (``PushCube-v1``, ...) call
:func:`attach_contact_impulses` once after ``gym.make``: it hooks the recorder into that env
instance's substep loop and adds the impulse entries to its ``info`` (and so to the TorchRL env's
keys), e.g.::

    env = gym.make("PushCube-v1", obs_mode="rgb", sensor_configs=dict(width=84, height=84))
    attach_contact_impulses(env, [env.unwrapped.obj], ["wood"])  # the cube sounds as wood

**Materials are acoustic only.** The material names choose how each object sounds (its modes and
their decay in :class:`~iscm_torchrl.transforms.ImpactAudio`, its ``material_id``); the objects
keep the task's physics (mass, friction, restitution). ``PushCube-v1``'s bodies carry ManiSkill's
default material (friction 0.3, restitution 0) and its scene ManiSkill's default bounce threshold,
2 m/s (PhysX applies restitution only to impacts faster than that; a 5 cm drop lands at 1 m/s),
so its impacts are plastic: a drop from height h gives ``m * sqrt(2 g h)``. SAPIEN reads the bounce threshold only
when it creates the scene (setting ``physx_system.config.bounce_threshold`` afterwards changes the
number it reports, not the simulation), so it cannot be lowered here; for bouncing impacts pass it,
and a restitution, to ``gym.make``::

    env = gym.make("PushCube-v1", obs_mode="rgb", sensor_configs=dict(width=84, height=84),
                   sim_config=dict(scene_config=dict(bounce_threshold=0.2),        # the PushOut tasks' value
                                   default_materials_config=dict(restitution=0.5)))  # bodies without their own

and a drop gives ``m * sqrt(2 g h) * (1 + e)``, ``e`` the average of the two bodies' restitutions
(``tests/tasks/test_contact_impulses.py`` checks both cases).
"""

from __future__ import annotations

from collections.abc import Sequence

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
        materials: their material names (:mod:`iscm_torchrl.materials`): how they sound and their
            ``material_id``, nothing else. Their physical material (friction, restitution) and
            mass stay the task's, and PhysX's bounce threshold stays the scene's (2 m/s on a stock
            task: plastic tabletop impacts); both are set at ``gym.make`` (``sim_config``, see
            the module docstring), since SAPIEN fixes the threshold when it builds the scene.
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
