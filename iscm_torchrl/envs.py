"""ManiSkill 3 as a TorchRL environment, and the ``make_env`` factory used by the trainer.

:class:`ManiSkillWrapper` keeps ManiSkill's torch tensors on the simulation device (no numpy round
trip) and has batch size ``[num_envs]``. Keys (N = num_envs, C cubes, S physics substeps a step):

=====================  ===========================  ==========================================
key                    dtype, shape                 meaning
=====================  ===========================  ==========================================
``pixels``             uint8 [N, 3, H, W]           the task's first camera, channels first
``impact_impulse``     float32 [N, C, S]            impact impulse per cube and substep, N*s
``impact_partner``     int64 [N, C, S]              0 none, 1 table, 2 robot, 3 another cube
``scrape``             float32 [N, C, S]            sliding speed x normal force, W
``material_id``        int64 [N, C]                 row of :data:`iscm_torchrl.materials.MATERIALS`
``mic_distance``       float32 [N, C]               cube to microphone, m
``cube_displacement``  float32 [N, C]               xy distance from the episode's start, m
``success``            bool [N, 1]                  the task's success flag
``reward``             float32 [N, 1]
``done``, ``terminated``, ``truncated``  bool [N, 1]
=====================  ===========================  ==========================================

The impulse keys are present when the task's ``info`` has them (the PushOut tasks); a stock task
such as ``PushCube-v1`` gives pixels, reward, success and the done flags. With ``obs_mode="state"``
the flat state vector is ``observation`` instead of ``pixels``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import CatFrames, Compose, EnvBase, TransformedEnv

import iscm_torchrl.tasks  # noqa: F401  (registers the PushOut tasks and the robot)
from iscm_torchrl.tasks import TASKS
from iscm_torchrl.transforms import IMPULSE_KEYS, sound_transforms

__all__ = ["ManiSkillWrapper", "make_env", "resolve_task", "INFO_KEYS"]

# ManiSkill info entry -> (TorchRL key, dtype). Per-substep impulses are ``impact_impulse`` here;
# ManiSkill's own ``info["impact_impulse"]`` is their sum over the step.
INFO_KEYS: dict[str, tuple[str, torch.dtype]] = {
    "impact_impulse_substeps": ("impact_impulse", torch.float32),
    "impact_partner": ("impact_partner", torch.int64),
    "scrape": ("scrape", torch.float32),
    "material_id": ("material_id", torch.int64),
    "mic_distance": ("mic_distance", torch.float32),
    "cube_displacement": ("cube_displacement", torch.float32),
    "tcp_height": ("tcp_height", torch.float32),
}


def resolve_task(task: str) -> str:
    """ManiSkill env id of a hydra task name (``push_out_three``) or of any registered env id."""
    from mani_skill.utils.registration import REGISTERED_ENVS

    env_id = TASKS.get(task, task)
    if env_id not in REGISTERED_ENVS:
        raise ValueError(f"unknown task {task!r}; allowed: {', '.join(TASKS)} or a ManiSkill env id "
                         f"such as PushCube-v1")
    return env_id


_KEPT_RENDER_SYSTEMS: list = []


def keep_render_engine(maniskill_env) -> None:
    """Keep SAPIEN's render engine, on ``maniskill_env``'s render device, for the rest of the process.

    SAPIEN tears its render engine down with the last render system that uses it and builds it
    again for the next; on Mesa's llvmpipe the first picture of a fresh engine takes 20 s on a
    2-core EPYC (measured 2026-12-22; a step's picture then takes milliseconds). Without this, every
    env built after the previous one closed (each stage of a run, each test) pays that again. One
    idle render system (no scene, no camera) holds the engine; what any env renders is unchanged."""
    import sapien
    from mani_skill.render.utils import can_render

    device = getattr(maniskill_env, "_render_device", None)  # where ManiSkill's BaseEnv renders
    if _KEPT_RENDER_SYSTEMS or device is None or not can_render(device):
        return
    _KEPT_RENDER_SYSTEMS.append(sapien.render.RenderSystem(device))


class ManiSkillWrapper(EnvBase):
    """A TorchRL env around a ManiSkill 3 env built with ``gym.make``.

    Args:
        env: a ManiSkill env (``gym.make(env_id, ...)``, optionally wrapped by gymnasium).
        camera: sensor name for ``pixels``; default the task's first camera.
        max_episode_steps: truncation horizon; default the env's registered one.

    Terminated is the task's success (or fail) flag; truncated is elapsed steps reaching
    ``max_episode_steps``. Partial resets (``"_reset"`` masks) reset only those sub-scenes.
    """

    def __init__(self, env: gym.Env, *, camera: str | None = None, max_episode_steps: int | None = None):
        base = env.unwrapped
        keep_render_engine(base)
        self._env = base
        num_envs = base.num_envs
        if max_episode_steps is None:
            spec_steps = getattr(getattr(env, "spec", None), "max_episode_steps", None)
            max_episode_steps = spec_steps or getattr(env, "_max_episode_steps", None)
        if max_episode_steps is None:
            raise ValueError("max_episode_steps is unknown for this env; pass it explicitly")
        self.max_episode_steps = int(max_episode_steps)
        super().__init__(device=base.device, batch_size=torch.Size([num_envs]))
        self._next_seed: int | None = None

        obs, info = base.reset()
        self._pixels = isinstance(obs, dict) and "sensor_data" in obs
        if self._pixels:
            cams = list(obs["sensor_data"])
            self._camera = camera or cams[0]
            if self._camera not in obs["sensor_data"] or "rgb" not in obs["sensor_data"][self._camera]:
                raise ValueError(f"camera {self._camera!r} has no rgb output; cameras: {', '.join(cams)}")
        self._info_keys = [k for k in INFO_KEYS if k in info]
        self._make_specs(obs, info)

    @property
    def maniskill_env(self):
        """The ManiSkill ``BaseEnv`` (for ``get_state_dict``, the cubes, the scene...)."""
        return self._env

    def _make_specs(self, obs: Any, info: dict) -> None:
        n, dev = self.batch_size, self.device
        obs_spec = Composite(shape=n, device=dev)
        if self._pixels:
            shape = self._read_pixels(obs).shape
            obs_spec["pixels"] = Bounded(0, 255, shape=shape, dtype=torch.uint8, device=dev)
        elif isinstance(obs, dict):
            raise ValueError("obs_mode gives a dict without camera data; use obs_mode='rgb' or 'state'")
        else:
            obs_spec["observation"] = Unbounded(shape=obs.shape, dtype=torch.float32, device=dev)
        for mk in self._info_keys:
            key, dtype = INFO_KEYS[mk]
            shape = info[mk].shape
            if key == "impact_partner":
                obs_spec[key] = Categorical(4, shape=shape, dtype=dtype, device=dev)
            elif key == "material_id":
                from iscm_torchrl.materials import MATERIALS

                obs_spec[key] = Categorical(len(MATERIALS), shape=shape, dtype=dtype, device=dev)
            else:
                obs_spec[key] = Unbounded(shape=shape, dtype=dtype, device=dev)
        obs_spec["success"] = Categorical(2, shape=(*n, 1), dtype=torch.bool, device=dev)
        self.observation_spec = obs_spec
        space = self._env.single_action_space
        self.action_spec = Bounded(
            torch.as_tensor(space.low, device=dev).expand(*n, *space.shape),
            torch.as_tensor(space.high, device=dev).expand(*n, *space.shape),
            shape=(*n, *space.shape), dtype=torch.float32, device=dev)
        self.reward_spec = Unbounded(shape=(*n, 1), dtype=torch.float32, device=dev)
        done = Categorical(2, shape=(*n, 1), dtype=torch.bool, device=dev)
        self.done_spec = Composite(done=done, terminated=done.clone(), truncated=done.clone(), shape=n, device=dev)

    def _read_pixels(self, obs: dict) -> torch.Tensor:
        rgb = obs["sensor_data"][self._camera]["rgb"]  # [N, H, W, 3] uint8
        return rgb.permute(0, 3, 1, 2).contiguous()

    def _observation(self, obs: Any, info: dict) -> dict[str, torch.Tensor]:
        out = {"pixels": self._read_pixels(obs)} if self._pixels else {"observation": obs.float()}
        for mk in self._info_keys:
            key, dtype = INFO_KEYS[mk]
            out[key] = info[mk].to(dtype)
        success = info.get("success")
        if success is None:
            success = torch.zeros(self.batch_size, dtype=torch.bool, device=self.device)
        out["success"] = success.reshape(*self.batch_size, 1).bool()
        return out

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        options = {}
        if tensordict is not None and "_reset" in tensordict.keys():
            idx = tensordict["_reset"].reshape(self.batch_size).nonzero().flatten()
            if len(idx) < self.batch_size[0]:
                options["env_idx"] = idx
        seed, self._next_seed = self._next_seed, None
        obs, info = self._env.reset(seed=seed, options=options)
        td = self._observation(obs, info)
        false = torch.zeros((*self.batch_size, 1), dtype=torch.bool, device=self.device)
        td.update(done=false, terminated=false.clone(), truncated=false.clone())
        return TensorDict(td, batch_size=self.batch_size, device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        # NaN actions: ManiSkill raises ValueError on the CPU, the PushOut tasks on both backends.
        obs, reward, terminated, _, info = self._env.step(tensordict.get("action"))
        truncated = torch.as_tensor(self._env.elapsed_steps, device=self.device).reshape(-1) >= self.max_episode_steps
        td = self._observation(obs, info)
        shape = (*self.batch_size, 1)
        terminated = terminated.reshape(shape).bool()
        truncated = truncated.expand(self.batch_size[0]).reshape(shape)
        td.update(reward=reward.reshape(shape).float(), terminated=terminated, truncated=truncated,
                  done=terminated | truncated)
        return TensorDict(td, batch_size=self.batch_size, device=self.device)

    def _set_seed(self, seed: int | None) -> None:
        # ManiSkill seeds at reset: the next reset uses this seed (episode layout, robot, audio noise).
        self._next_seed = seed

    def close(self, *, raise_if_closed: bool = True) -> None:
        self._env.close()
        super().close(raise_if_closed=raise_if_closed)


def make_env(task: str, *, num_envs: int = 1, device: str | torch.device | None = None, sound: bool = True,
             frame_stack: int = 3, seed: int = 0, **maniskill_kwargs: Any) -> EnvBase:
    """A TorchRL env for a hydra task name (``push_out_three``) or any ManiSkill env id.

    The ManiSkill env is wrapped by :class:`ManiSkillWrapper`; with ``sound`` the transforms
    :func:`~iscm_torchrl.transforms.sound_transforms` add ``audio`` [N, T], ``spectrogram``
    [N, 1, 32, 32] and ``sound_event`` [N, 1]; then ``CatFrames`` stacks ``frame_stack`` steps:
    ``pixels`` [N, 3 * k, H, W], ``spectrogram`` [N, k, 32, 32], ``sound_event`` [N, k].

    Args:
        task: hydra task name (see :data:`iscm_torchrl.tasks.TASKS`) or ManiSkill env id.
        num_envs: parallel sub-scenes; more than one needs the GPU simulator (CUDA).
        device: ``"cpu"`` (``physx_cpu``) or ``"cuda"`` (``physx_cuda``); default: CUDA when
            ``num_envs > 1``, else CPU.
        sound: add the sound transforms (pre-training); ``False`` for fine-tuning. A stock task
            needs its impulses attached first (:func:`iscm_torchrl.tasks.attach_contact_impulses`).
        frame_stack: steps stacked by ``CatFrames`` (1: none).
        seed: seed of the first reset and of the audio noise.
        **maniskill_kwargs: passed to ``gym.make`` (``control_mode``, ``obs_mode``,
            ``sim_backend``, ``sensor_configs``, ``reward_mode``...).
    """
    env_id = resolve_task(task)
    if num_envs < 1:
        raise ValueError(f"num_envs must be at least 1, got {num_envs}")
    if frame_stack < 1:
        raise ValueError(f"frame_stack must be at least 1, got {frame_stack}")
    device = torch.device(device) if device is not None else torch.device("cuda" if num_envs > 1 else "cpu")
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {device} asked for but CUDA is not available; use device='cpu' with num_envs=1")
    if num_envs > 1 and device.type != "cuda":
        raise ValueError(f"num_envs={num_envs} needs the GPU simulator (physx_cuda) and CUDA; "
                         "on the CPU (physx_cpu) ManiSkill runs one env per process: use num_envs=1")
    maniskill_kwargs.setdefault("obs_mode", "rgb")
    maniskill_kwargs.setdefault("sim_backend", "physx_cuda" if device.type == "cuda" else "physx_cpu")
    if env_id not in TASKS.values():
        # Stock tasks: the paper's 84x84 frames unless asked otherwise.
        maniskill_kwargs.setdefault("sensor_configs", dict(width=84, height=84))
    base = ManiSkillWrapper(gym.make(env_id, num_envs=num_envs, **maniskill_kwargs))
    base.set_seed(seed)
    transforms = []
    if sound:
        missing = [k for k in IMPULSE_KEYS if k not in base.observation_spec.keys()]
        if missing:
            raise ValueError(f"{env_id} gives no contact impulses ({', '.join(missing)} missing): use sound=False, "
                             "or attach them with iscm_torchrl.tasks.attach_contact_impulses and compose "
                             "iscm_torchrl.transforms.sound_transforms yourself")
        # a PushOut task's cubes ring at their own edge's modes; a stock task's at ImpactAudio's default
        size = {"cube_size": base.maniskill_env.cube_size} if hasattr(base.maniskill_env, "cube_size") else {}
        transforms += sound_transforms(control_freq=base.maniskill_env.control_freq, seed=seed, **size)
    if frame_stack > 1:
        images = (["pixels"] if "pixels" in base.observation_spec.keys() else []) + (["spectrogram"] if sound else [])
        if images:
            transforms.append(CatFrames(frame_stack, dim=-3, in_keys=images))
        if sound:
            transforms.append(CatFrames(frame_stack, dim=-1, in_keys=["sound_event"]))
    return TransformedEnv(base, Compose(*transforms))
