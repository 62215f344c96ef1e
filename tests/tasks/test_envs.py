"""The ManiSkill -> TorchRL wrapper and make_env."""

import pytest
import torch
from mani_skill.utils.structs import Pose
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from iscm_torchrl.envs import make_env
from iscm_torchrl.tasks import CUBE_SIZE, TASKS


@pytest.fixture(scope="module")
def env():
    e = make_env("push_out_three", seed=0, sound=False, frame_stack=1)
    yield e
    e.close()


@pytest.mark.parametrize("task", [*TASKS, "PushCube-v1"])
def test_check_env_specs(task):
    e = make_env(task, sound=task in TASKS)  # the default: sound and 3 stacked frames
    check_env_specs(e)
    e.close()


def test_default_env_has_sound_and_stacked_frames():
    e = make_env("push_out_three", seed=0)
    td = e.rollout(4)
    assert td["next", "pixels"].shape == (1, 4, 9, 84, 84)
    assert td["next", "spectrogram"].shape == (1, 4, 3, 32, 32)
    assert td["next", "sound_event"].shape == (1, 4, 3) and td["next", "sound_event"].dtype == torch.bool
    assert td["next", "audio"].shape == (1, 4, 800)
    # The newest frame is the last of the stack and equals the camera's frame.
    rgb = e.maniskill_env.get_obs()["sensor_data"]["base_camera"]["rgb"].permute(0, 3, 1, 2)
    assert torch.equal(td["next", "pixels"][:, -1, 6:], rgb)
    e.close()


def test_sound_off_drops_the_sound_keys():
    e = make_env("push_out_ceramic", sound=False)
    td = e.reset()
    assert td["pixels"].shape == (1, 9, 84, 84)
    assert not {"audio", "spectrogram", "sound_event"} & set(td.keys())
    e.close()


def test_keys_shapes_dtypes_and_device(env):
    td = env.reset()
    assert td["pixels"].shape == (1, 3, 84, 84) and td["pixels"].dtype == torch.uint8
    assert td["impact_impulse"].shape == (1, 3, 5) and td["impact_impulse"].dtype == torch.float32
    assert td["impact_partner"].dtype == torch.int64 and td["scrape"].shape == (1, 3, 5)
    assert td["material_id"].tolist() == [[0, 1, 2]] and td["mic_distance"].shape == (1, 3)
    assert td["success"].shape == (1, 1) and td["success"].dtype == torch.bool
    out = env.step(td.set("action", env.action_spec.rand()))
    assert out["next", "reward"].shape == (1, 1)
    for key in ("done", "terminated", "truncated"):
        assert out["next", key].dtype == torch.bool
    assert all(v.device == env.device for v in out.values(include_nested=True, leaves_only=True))
    assert env.batch_size == torch.Size([1])


def test_pixels_are_the_camera_frame_channels_first(env):
    td = env.reset()
    rgb = env.maniskill_env.get_obs()["sensor_data"]["base_camera"]["rgb"]
    assert torch.equal(td["pixels"], rgb.permute(0, 3, 1, 2))


def test_set_seed_reproduces_the_episode():
    env = make_env("push_out_wood", seed=0, sound=False, frame_stack=1)  # one cube: its start is drawn

    def run():
        env.set_seed(42)
        return env.rollout(5, policy=lambda td: td.set("action", torch.full((1, 4), 0.3)))
    a, b = run(), run()
    assert torch.equal(a["next", "pixels"], b["next", "pixels"])
    env.set_seed(43)
    assert not torch.equal(env.reset()["pixels"], a["pixels"][:, 0])
    env.close()


def test_truncated_at_50_steps_and_rollout_resets(env):
    env.set_seed(0)
    td = env.rollout(60, policy=lambda td: td.set("action", torch.tensor([[-1.0, 0.0, 1.0, -1.0]])),
                     break_when_any_done=False)
    truncated = td["next", "truncated"][0, :, 0]
    assert truncated.nonzero().flatten().tolist() == [49]
    assert td["next", "done"][0, 49, 0] and not td["next", "terminated"][0, 49, 0]
    assert not td["next", "done"][0, 50:].any()  # a new episode after the reset


def test_success_terminates(env):
    env.set_seed(0)
    td = env.reset()
    for cube, y in zip(env.maniskill_env.cubes, (0.3, -0.3, 0.35)):
        cube.set_pose(Pose.create_from_pq(p=torch.tensor([[0.0, y, CUBE_SIZE / 2]])))
    out = env.step(td.set("action", torch.tensor([[-1.0, 0.0, 1.0, -1.0]])))
    assert out["next", "success"].item() and out["next", "terminated"].item() and out["next", "done"].item()
    assert out["next", "reward"].item() == pytest.approx(1 - 1 / 50)


def test_nan_action_raises(env):
    td = env.reset()
    with pytest.raises(ValueError, match="NaN"):
        env.step(td.set("action", torch.tensor([[0.0, float("nan"), 0.0, 0.0]])))


def test_bad_arguments_give_clear_errors():
    with pytest.raises(ValueError, match="unknown task 'push_out_nine'; allowed: push_out_three"):
        make_env("push_out_nine")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="num_envs=4 needs the GPU simulator"):
            make_env("push_out_three", num_envs=4, device="cpu")
        with pytest.raises(ValueError, match="CUDA is not available"):
            make_env("push_out_three", num_envs=4)


def test_state_obs_mode_gives_observation_vector():
    e = make_env("push_out_wood", obs_mode="state", sound=False)
    td = e.reset()
    assert "pixels" not in td.keys() and td["observation"].ndim == 2
    check_env_specs(e)
    e.close()


def test_stock_pushcube_has_pixels_and_no_impulses():
    with pytest.raises(ValueError, match="PushCube-v1 gives no contact impulses"):
        make_env("PushCube-v1")
    e = make_env("PushCube-v1", sound=False, frame_stack=1)
    td = e.rollout(2)
    assert td["next", "pixels"].shape == (1, 2, 3, 84, 84)
    assert "impact_impulse" not in td.keys()
    assert isinstance(td, TensorDict)
    e.close()


def test_the_render_engine_is_kept_and_a_later_env_renders_the_same():
    """One idle render system holds SAPIEN's engine for the process (iscm_torchrl.envs.keep_render_engine):
    after an env is closed the next one reuses it (no 20 s rebuild) and renders the same first frame."""
    from iscm_torchrl import envs

    first = []
    for _ in range(2):
        e = make_env("push_out_ceramic", sound=False, seed=3)
        first.append(e.reset()["pixels"])
        e.close()
    assert len(envs._KEPT_RENDER_SYSTEMS) == 1
    assert torch.equal(first[0], first[1])
