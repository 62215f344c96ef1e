"""PushOut tasks: resets, determinism, state round trip, reward and success, rendering."""

import numpy as np
import pytest
import torch
from mani_skill.utils.structs import Pose

from iscm_torchrl.materials import get_material
from iscm_torchrl.tasks import CIRCLE_RADIUS, CUBE_SIZE
from iscm_torchrl.tasks.scripted import scripted_push_actions
from tests.conftest import PARK, SINGLE_TASKS, make


def _cube_xy(env):
    return torch.stack([c.pose.p[0, :2] for c in env.cubes])


def _yaws(env) -> torch.Tensor:
    q = torch.stack([c.pose.q[0] for c in env.cubes])  # [C, 4], wxyz, turned about z alone
    return 2 * torch.atan2(q[:, 3], q[:, 0])


def test_base_env_exposes_cubes_and_the_reference_masses(three_state):
    assert three_state.cube_materials == ["wood", "metal", "ceramic"]
    assert len(three_state.cubes) == 3
    masses = [c._bodies[0].mass for c in three_state.cubes]
    assert masses == pytest.approx([0.1, 2.0, 1.0], rel=1e-4)  # the reference env's, whatever the edge


def test_real_masses_are_density_times_volume():
    env = make("PushOutThree-v1", cube_masses="real", cube_size=0.05)
    for cube, name in zip(env.cubes, env.cube_materials):
        assert cube._bodies[0].mass == pytest.approx(get_material(name).density * 0.05**3, rel=1e-4)
    env.close()


def test_three_cubes_start_at_the_reference_spots_with_no_yaw(three_state):
    """ManipulateSound's manipulation.py: base frame wood (0.45, -0.10), ceramic (0.45, 0.10), metal
    (0.25, 0), the base 0.35 m behind the circle's centre; no jitter, no yaw."""
    expect = torch.tensor([[0.10, -0.10], [-0.10, 0.0], [0.10, 0.10]])  # wood, metal, ceramic
    for seed in range(3):
        three_state.reset(seed=seed)
        assert torch.allclose(_cube_xy(three_state), expect, atol=1e-6)
        assert torch.allclose(_yaws(three_state), torch.zeros(3), atol=1e-6)
        z = torch.stack([c.pose.p[0, 2] for c in three_state.cubes])
        assert torch.allclose(z, torch.full((3,), CUBE_SIZE / 2))


def test_jittered_layout_is_ours_before():
    env = make("PushOutThree-v1", cube_layout="jittered")
    yaws = []
    for seed in range(5):
        env.reset(seed=seed)
        ref = torch.tensor(env.jittered_three_xy)
        assert (_cube_xy(env) - ref).abs().max() <= env.jitter + 1e-6
        yaws.append(_yaws(env))
    assert torch.stack(yaws).std() > 0.1, "no yaw"
    env.close()


@pytest.mark.parametrize("layout, low, high", [("reference", 0.045, 0.055), ("jittered", 0.062, 0.072)])
def test_single_cube_radius_is_uniform_on_the_reference_layout(layout, low, high):
    """The reference draws the radius uniformly in [0, 0.1] m (mean 0.05); ours drew the point
    uniformly over the disc (mean radius 0.067). 200 resets: the mean's standard error is 2 mm."""
    env = make("PushOutWood-v1", cube_layout=layout)
    radii = []
    for seed in range(200):
        env.reset(seed=seed)
        radii.append(torch.linalg.norm(_cube_xy(env)[0]).item())
    assert max(radii) <= 0.1 + 1e-6
    assert low < np.mean(radii) < high
    env.close()


def test_seeded_reset_reproduces_the_observation():
    env = make("PushOutWood-v1", obs_mode="rgb")
    obs_a, _ = env.reset(seed=7)
    pix_a = obs_a["sensor_data"]["base_camera"]["rgb"].clone()
    xy_a = _cube_xy(env)
    env.reset(seed=8)
    assert not torch.equal(_cube_xy(env), xy_a)
    obs_b, _ = env.reset(seed=7)
    assert torch.equal(obs_b["sensor_data"]["base_camera"]["rgb"], pix_a)
    assert torch.equal(_cube_xy(env), xy_a)
    env.close()


def _rollout(env, seed, steps=20):
    env.reset(seed=seed)
    out = []
    for action in scripted_push_actions(env)[:steps]:
        obs, _, _, _, info = env.step(action)
        out.append((obs.clone(), info["impact_impulse_substeps"].clone(), info["scrape"].clone()))
    return out


def test_same_seed_same_episode_and_impulses(three_state):
    a = _rollout(three_state, seed=3)
    b = _rollout(three_state, seed=3)
    for (oa, ia, sa), (ob, ib, sb) in zip(a, b):
        assert torch.equal(oa, ob) and torch.equal(ia, ib) and torch.equal(sa, sb)
    assert sum(i.sum() for _, i, _ in a) > 0.1, "the scripted push never hit a cube"


def test_unseeded_resets_follow_the_seed():
    env = make("PushOutWood-v1")
    env.reset(seed=11)
    seeded = _cube_xy(env)
    env.reset()
    first = _cube_xy(env)
    assert not torch.equal(first, seeded)
    env.reset(seed=11)
    env.reset()
    assert torch.equal(_cube_xy(env), first)
    env.close()


def test_state_dict_round_trip(three_state):
    env = three_state
    env.reset(seed=2)
    gen = torch.Generator().manual_seed(0)
    for _ in range(5):
        env.step(torch.rand(4, generator=gen) * 2 - 1)
    state = env.get_state_dict()
    qpos = env.agent.robot.get_qpos().clone()
    poses = [c.pose.raw_pose.clone() for c in env.cubes]
    for _ in range(5):
        env.step(torch.rand(4, generator=gen) * 2 - 1)
    env.set_state_dict(state)
    assert torch.equal(env.agent.robot.get_qpos(), qpos)
    for c, p in zip(env.cubes, poses):
        assert torch.equal(c.pose.raw_pose, p)
    again = env.get_state_dict()
    for key in ("actors", "articulations"):
        for name, value in state[key].items():
            assert torch.allclose(again[key][name], value), name


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_actions_raise_value_error(three_state, bad):
    three_state.reset(seed=0)
    with pytest.raises(ValueError, match="NaN or infinite"):
        three_state.step(torch.tensor([0.0, bad, 0.0, 0.0]))


def _place(env, xy, z=CUBE_SIZE / 2):
    for cube, (x, y) in zip(env.cubes, xy):
        cube.set_pose(Pose.create_from_pq(p=torch.tensor([[x, y, z]])))


def test_reward_success_and_termination(three_state):
    env = three_state
    env.reset(seed=0)
    _, reward, terminated, _, info = env.step(PARK)
    assert not info["success"].item() and not terminated.item()
    assert reward.item() == pytest.approx(-1 / 50)

    env.reset(seed=0)
    _place(env, [(0.0, 0.3), (0.0, -0.3), (0.3, 0.0)])
    _, reward, terminated, _, info = env.step(PARK)
    assert info["success"].item() and terminated.item()
    assert reward.item() == pytest.approx(1 - 1 / 50)

    env.reset(seed=0)  # two out, one just inside the rim: no success
    _place(env, [(0.0, 0.3), (0.0, -0.3), (CIRCLE_RADIUS - 0.01, 0.0)])
    _, _, terminated, _, info = env.step(PARK)
    assert not info["success"].item() and not terminated.item()


def test_a_cube_off_the_table_counts_as_out(three_state):
    env = three_state
    env.reset(seed=0)
    _place(env, [(0.0, 0.3), (0.0, -0.3)])
    # The third cube on the floor, beyond the table's far edge.
    env.cubes[2].set_pose(Pose.create_from_pq(p=torch.tensor([[0.8, 0.0, -0.75 + CUBE_SIZE / 2]])))
    _, _, terminated, _, info = env.step(PARK)
    assert info["success"].item() and terminated.item()


def test_rgb_observation_has_no_proprioception_state_mode_has_it(three_rgb, three_state):
    obs, _ = three_rgb.reset(seed=0)
    assert obs["agent"] == {} and obs["extra"] == {}
    rgb = obs["sensor_data"]["base_camera"]["rgb"]
    assert rgb.shape == (1, 84, 84, 3) and rgb.dtype == torch.uint8
    state, _ = three_state.reset(seed=0)
    assert state.shape[-1] > 20  # qpos, qvel, tcp and cube poses


@pytest.mark.parametrize("material", list(SINGLE_TASKS))
def test_frame_is_not_blank_and_shows_the_cube_colour(material):
    env = make(SINGLE_TASKS[material], obs_mode="rgb")
    obs, _ = env.reset(seed=0)
    with_cube = obs["sensor_data"]["base_camera"]["rgb"][0].float()
    assert with_cube.std() > 10, "blank frame"
    _place(env, [(0.8, 0.5)], z=-0.5)  # out of view, nothing else moved
    without = env.get_obs()["sensor_data"]["base_camera"]["rgb"][0].float()
    mask = (with_cube - without).abs().sum(-1) > 60
    assert mask.sum() >= 4, "the cube is not visible"
    mean = with_cube[mask].mean(0)  # RGB of the cube's pixels
    r, g, b = mean.tolist()
    if material == "wood":  # brown
        assert r > g > b
    elif material == "metal":  # red
        assert r > 1.5 * g and r > 1.5 * b
    else:  # blue
        assert b > 1.5 * r and b > g
    env.close()


def test_microphone_distance(three_state):
    env = three_state
    _, info = env.reset(seed=0)
    mic = torch.tensor(env.mic_position)
    expect = torch.linalg.norm(torch.stack([c.pose.p[0] for c in env.cubes]) - mic, dim=-1)
    assert torch.allclose(info["mic_distance"][0], expect)
    assert info["material_id"].tolist() == [[0, 1, 2]]


@pytest.mark.parametrize("task", ["PushOutThree-v1", *SINGLE_TASKS.values()])
def test_scripted_push_solves_the_task(task):
    env = make(task)
    _, info = env.reset(seed=0)
    assert info["cube_displacement"].max() < 1e-3  # nothing moved yet
    start = _cube_xy(env)
    for action in scripted_push_actions(env):
        _, _, terminated, _, info = env.step(action)
        if terminated.item():
            break
    assert info["success"].item()
    # Displacement is the xy distance from the episode's start; success needs at least the
    # distance from inside the circle to outside it for some cube.
    expect = torch.linalg.norm(_cube_xy(env) - start, dim=-1)
    assert torch.allclose(info["cube_displacement"][0], expect, atol=1e-5)
    assert info["cube_displacement"].max() > 0.05
    env.close()


@pytest.mark.parametrize("control_mode", ["pd_ee_pos", "pd_ee_delta_pos", "pd_joint_delta_pos"])
def test_state_round_trip_restores_the_controller_in_every_control_mode(control_mode):
    """ManiSkill's convention: set_state_dict(get_state_dict()) gives back the same observation
    (the pd_ee_pos target pose included) and the same next step."""
    env = make("PushOutThree-v1", control_mode=control_mode)
    env.reset(seed=3)
    gen = torch.Generator().manual_seed(0)
    dim = env.action_space.shape[-1]
    for _ in range(5):
        env.step(torch.rand(dim, generator=gen) * 2 - 1)
    state, obs = env.get_state_dict(), env.get_obs()
    action = torch.rand(dim, generator=gen) * 2 - 1
    after = env.step(action)[0]
    for _ in range(20):
        env.step(torch.rand(dim, generator=gen) * 2 - 1)
    env.set_state_dict(state)
    assert torch.allclose(env.get_obs(), obs, atol=1e-5)
    assert torch.allclose(env.step(action)[0], after, atol=1e-4)
    env.close()


def test_state_round_trip_through_the_torchrl_wrapper():
    """The same next transition from a restored state, read through ManiSkillWrapper (pd_ee_pos, rgb)."""
    from iscm_torchrl.envs import make_env

    env = make_env("push_out_three", sound=False, frame_stack=1, seed=4)
    td = env.reset()
    for _ in range(5):
        td = env.step(td.set("action", env.action_spec.rand()))["next"].exclude("reward", "done", "terminated",
                                                                                 "truncated")
    base = env.base_env.maniskill_env
    state = base.get_state_dict()
    action = env.action_spec.rand()
    first = env.step(td.clone().set("action", action))["next"]
    for _ in range(10):
        env.step(td.clone().set("action", env.action_spec.rand()))
    base.set_state_dict(state)
    again = env.step(td.clone().set("action", action))["next"]
    assert (first["pixels"].int() - again["pixels"].int()).abs().max() <= 1
    # A restored state does not restore PhysX's contact warm-start cache, so an impact's impulse
    # may differ in its fourth or fifth digit (5.31915 N s against 5.31942, measured).
    assert torch.allclose(first["impact_impulse"], again["impact_impulse"], rtol=1e-3, atol=1e-5)
    env.close()


def test_cube_size_floor_and_arm_speed_settings_change_the_scene():
    """``cube_size`` sets the cubes' edge (their resting height), ``ee_floor`` the box's lowest target,
    ``arm_speed`` every arm joint's limit: the URDF's 6.5 rad/s by default, the actuators' with ``real``."""
    from iscm_torchrl.tasks.robots.open_manipulator_p.open_manipulator_p import URDF_VELOCITY

    default = make("PushOutCeramic-v1")
    assert all(default.agent.joint_velocity[n] == URDF_VELOCITY for n in default.agent.arm_joint_names)
    default.close()
    env = make("PushOutCeramic-v1", cube_size=0.05, ee_floor=0.04, arm_speed="real")
    env.reset(seed=0)
    assert env.cubes[0].pose.p[0, 2].item() == pytest.approx(0.025, abs=1e-4)
    (half,) = [s.half_size for s in env.cubes[0]._bodies[0].get_collision_shapes()]
    assert half.tolist() == pytest.approx([0.025] * 3)
    assert env.agent.ee_workspace[0][2] == 0.04
    assert env.agent.joint_velocity["joint1"] == pytest.approx(33.1 * 2 * np.pi / 60)
    low = env.agent.controller.controllers["arm"].config.pos_lower
    assert low[2] == 0.04
    env.close()
