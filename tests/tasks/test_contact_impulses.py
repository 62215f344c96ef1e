"""Contact impulses checked against physics: drops, rest, sliding, partners."""

import math

import numpy as np
import pytest
import torch
from mani_skill.utils.structs import Pose

from iscm_torchrl.materials import get_material
from iscm_torchrl.tasks import CUBE_SIZE, PARTNER_CUBE, PARTNER_ROBOT, PARTNER_TABLE
from iscm_torchrl.tasks.scripted import scripted_push_actions
from tests.conftest import PARK, SINGLE_TASKS, make

G = 9.81


def _substep_series(env, steps, action=PARK):
    """Per-substep impact impulse, partner and scrape of every cube over ``steps`` steps: [C, steps*S]."""
    imp, partner, scrape = [], [], []
    for _ in range(steps):
        _, _, _, _, info = env.step(action)
        imp.append(info["impact_impulse_substeps"][0])
        partner.append(info["impact_partner"][0])
        scrape.append(info["scrape"][0])
        assert torch.allclose(info["impact_impulse"][0], info["impact_impulse_substeps"][0].sum(-1))
    return torch.cat(imp, -1), torch.cat(partner, -1), torch.cat(scrape, -1)


@pytest.fixture(scope="module", params=list(SINGLE_TASKS))
def single(request):
    env = make(SINGLE_TASKS[request.param])
    yield request.param, env
    env.close()


@pytest.mark.parametrize("h", [0.02, 0.05, 0.1])
def test_drop_impulse_matches_m_sqrt_2gh_1_plus_e(single, h):
    material, env = single
    env.reset(seed=0)
    cube = env.cubes[0]
    cube.set_pose(Pose.create_from_pq(p=torch.tensor([[0.05, 0.05, CUBE_SIZE / 2 + h]])))
    imp, partner, _ = _substep_series(env, 8)
    first = imp[0].nonzero().flatten()[0].item()
    m = cube._bodies[0].mass
    restitution = 0.5 * (get_material(material).restitution + get_material("table").restitution)  # PhysX's average
    expect = m * math.sqrt(2 * G * h) * (1 + restitution)
    assert imp[0, first].item() == pytest.approx(expect, rel=0.08)
    assert partner[0, first].item() == PARTNER_TABLE
    # The impact lands in the substep of the free-fall time sqrt(2h/g) (substeps of 10 ms).
    dt = env.scene.px.timestep
    assert abs((first + 1) * dt - math.sqrt(2 * h / G)) <= dt
    # The bounce lands later with a smaller impulse (restitution < 1).
    later = imp[0, first + 1:]
    assert 0 < later.max() < imp[0, first]


@pytest.mark.parametrize("task", ["PushOutThree-v1", *SINGLE_TASKS.values()])
def test_silence_at_rest(task):
    env = make(task)
    for seed in range(6):
        env.reset(seed=seed)
        imp, partner, scrape = _substep_series(env, 30)
        assert imp.abs().max() == 0 and (partner == 0).all(), seed
        assert scrape.max() < 0.05  # W; the settling cubes creep by less than a few mm/s
    env.close()


def test_reduce_gives_the_same_on_numpy_and_torch(three_state):
    """The GPU backend runs the same reduction on torch tensors: check it against numpy."""
    from iscm_torchrl.tasks.contact_impulses import _reduce

    rec = three_state.impulses
    gen = np.random.default_rng(0)
    imp = gen.normal(size=rec._raw_impulse.shape).astype(np.float32) * 0.05
    v = gen.normal(size=rec._raw_v_rel.shape).astype(np.float32)
    fresh = np.array([False])
    args_np = (imp, v, fresh, rec._to_cube, rec._to_cube_kind, rec._min_rise, rec.dt)
    args_t = tuple(torch.from_numpy(a) if isinstance(a, np.ndarray) else a for a in args_np)
    for a, b in zip(_reduce(*args_np), _reduce(*args_t)):
        assert np.allclose(a, b.numpy(), atol=1e-6)
        assert a.shape == tuple(b.shape)


def test_sliding_cube_scrapes_with_speed_times_normal_force(single):
    _, env = single
    env.reset(seed=0)
    cube = env.cubes[0]
    cube.set_pose(Pose.create_from_pq(p=torch.tensor([[-0.05, 0.0, CUBE_SIZE / 2]])))
    cube.set_linear_velocity(torch.tensor([[0.5, 0.0, 0.0]]))
    imp, _, scrape = _substep_series(env, 1)
    m = cube._bodies[0].mass
    v = cube.linear_velocity[0, 0].item()
    # Sliding at 0.5 m/s decelerated by friction: speed x normal force, normal force = m g.
    assert scrape[0, 0].item() == pytest.approx(0.5 * m * G, rel=0.15)
    assert scrape[0, -1].item() == pytest.approx(v * m * G, rel=0.15)
    assert imp.sum() < 0.05 * m  # no impact from smooth sliding


def test_robot_and_cube_partners(three_state):
    env = three_state
    env.reset(seed=0)
    partners = set()
    for action in scripted_push_actions(env)[:14]:
        _, _, _, _, info = env.step(action)
        partners |= set(info["impact_partner"][0, 0].tolist())
    assert PARTNER_ROBOT in partners

    env.reset(seed=0)  # drop the metal cube on the wooden one
    wood = env.cubes[0].pose.p
    env.cubes[1].set_pose(Pose.create_from_pq(p=wood + torch.tensor([[0.0, 0.0, CUBE_SIZE + 0.03]])))
    imp, partner, _ = _substep_series(env, 4)
    hit = (partner[1] == PARTNER_CUBE).nonzero().flatten()
    assert len(hit) > 0
    k = hit[0].item()
    assert partner[0, k].item() == PARTNER_CUBE  # both cubes feel the impact
    # The metal cube's impulse on the wooden one is pressed on into the table: the wooden cube
    # takes the cube-cube impulse plus the rise of its table contact.
    assert imp[0, k].item() >= imp[1, k].item() > 0.1


# A stock task with the impulses attached: as built (ManiSkill's default material, restitution 0,
# bounce threshold 2 m/s: plastic impacts) and with the bounce threshold and a restitution set at
# gym.make, as attach_contact_impulses' docstring and the README say.
BOUNCY = dict(sim_config=dict(scene_config=dict(bounce_threshold=0.2), default_materials_config=dict(restitution=0.5)))


def _restitution(actor):
    import sapien

    body = actor._objs[0].find_component_by_type(sapien.physx.PhysxRigidBaseComponent)
    return body.collision_shapes[0].physical_material.restitution


@pytest.fixture(scope="module", params=["stock", "bouncy"])
def push_cube(request):
    import gymnasium as gym

    from iscm_torchrl.tasks import attach_contact_impulses

    env = gym.make("PushCube-v1", obs_mode="state", **(BOUNCY if request.param == "bouncy" else {}))
    attach_contact_impulses(env, [env.unwrapped.obj], ["wood"])
    yield request.param, env
    env.close()


@pytest.mark.parametrize("h", [0.05, 0.1])
def test_stock_task_drop_impulse_matches_m_sqrt_2gh_1_plus_e(push_cube, h):
    kind, env = push_cube
    base = env.unwrapped
    e = (_restitution(base.obj) + _restitution(base.table_scene.table)) / 2  # PhysX's average
    assert e == (0.0 if kind == "stock" else 0.5)
    env.reset(seed=0)
    base.obj.set_pose(Pose.create_from_pq(p=torch.tensor([[0.05, 0.05, base.cube_half_size + h]])))
    hold = torch.zeros(base.action_space.shape)  # pd_joint_delta_pos: the arm stays where it is
    imp, partner, _ = _substep_series(base, 8, hold)
    first = imp[0].nonzero().flatten()[0].item()
    m = base.obj._bodies[0].mass
    assert imp[0, first].item() == pytest.approx(m * math.sqrt(2 * G * h) * (1 + e), rel=0.1)
    assert partner[0, first].item() == PARTNER_TABLE
    later = imp[0, first + 1:].max().item()
    if kind == "stock":
        assert later == 0  # plastic: no bounce, whatever the material name says
    else:
        assert 0 < later < imp[0, first]
