"""networks: acting and smoothing noise, the critic's heads and the encoder, against hand computations.

Written to kill the mutants that survived ``mutmut run`` (docs/testing.md). Each test is fast
(well under a second) and seeded.
"""

import math

import pytest
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from iscm_torchrl.networks import (
    Actor,
    Encoder,
    ExplorationNoise,
    RandomShift,
    SmoothingNoise,
    TwinCritic,
    exploration_noise,
    make_agent_modules,
    orthogonal_init,
)


def test_acting_noise_is_action_plus_0p2_times_the_generators_normal_draw_clamped_to_pm1():
    """exploration_noise(a) = clamp(a + 0.2 * N(0, 1), -1, 1), N drawn from the given generator in
    the action's dtype; near a bound the clamp holds the action at exactly +-1."""
    action = torch.full((400, 3), -0.95, dtype=torch.float64)
    action[200:] = 0.95
    out = exploration_noise(action, generator=torch.Generator().manual_seed(7))
    draw = torch.randn(action.shape, generator=torch.Generator().manual_seed(7), dtype=torch.float64)
    expected = (action + 0.2 * draw).clamp(-1.0, 1.0)
    assert out.dtype == torch.float64
    torch.testing.assert_close(out, expected, rtol=0, atol=1e-15)
    assert (out[:200] == -1.0).sum() > 50 and (out[200:] == 1.0).sum() > 50  # both bounds hit
    assert out.min() == -1.0 and out.max() == 1.0


def test_acting_noise_std_scales_the_draw():
    """std=0.5: the noise is 0.5 times the same standard-normal draw."""
    action = torch.zeros(1000, 2)
    out = exploration_noise(action, std=0.05, generator=torch.Generator().manual_seed(3))
    draw = torch.randn(action.shape, generator=torch.Generator().manual_seed(3))
    torch.testing.assert_close(out, 0.05 * draw, rtol=0, atol=1e-7)


def test_exploration_noise_module_is_off_in_deterministic_modes_and_on_in_random():
    """ExplorationNoise passes the action unchanged under DETERMINISTIC, MODE and MEAN exploration
    (evaluation) and adds the acting noise (global RNG) under RANDOM."""
    action = torch.full((64, 4), 0.1)
    module = ExplorationNoise()
    for kind in (ExplorationType.DETERMINISTIC, ExplorationType.MODE, ExplorationType.MEAN):
        with set_exploration_type(kind):
            assert torch.equal(module(action), action)
    with set_exploration_type(ExplorationType.RANDOM):
        torch.manual_seed(11)
        noisy = module(action)
    torch.manual_seed(11)
    expected = (action + 0.2 * torch.randn(action.shape)).clamp(-1, 1)
    torch.testing.assert_close(noisy, expected, rtol=0, atol=1e-7)


def test_smoothing_noise_is_a_clipped_0p2_normal_and_an_action_clamped_inside_pm_1_minus_1e_6():
    """SmoothingNoise(a) = clamp(a + clip(0.2 N, -0.3, 0.3), -1 + 1e-6, 1 - 1e-6), N from its generator;
    std 0 returns the action itself."""
    action = torch.cat([torch.full((300, 2), 0.9), torch.full((300, 2), -0.9), torch.zeros(300, 2)])
    noise = SmoothingNoise(generator=torch.Generator().manual_seed(5))
    out = noise(action)
    draw = torch.randn(action.shape, generator=torch.Generator().manual_seed(5))
    expected = (action + (0.2 * draw).clamp(-0.3, 0.3)).clamp(-1 + 1e-6, 1 - 1e-6)
    torch.testing.assert_close(out, expected, rtol=0, atol=1e-7)
    assert out.max() == pytest.approx(1 - 1e-6, abs=1e-7) and out.min() == pytest.approx(-1 + 1e-6, abs=1e-7)
    off = SmoothingNoise(std=0.0)
    assert off(action) is action


def test_smoothing_noise_gradient_is_straight_through_the_clamp():
    """d out / d a = 1 also where the clamp is active."""
    action = torch.full((50, 2), 0.99, requires_grad=True)
    SmoothingNoise(generator=torch.Generator().manual_seed(0))(action).sum().backward()
    assert torch.equal(action.grad, torch.ones_like(action))


def test_orthogonal_init_gives_orthonormal_linear_rows_relu_gain_convs_and_zero_biases():
    """Linear: W W^T = I (rows orthonormal, gain 1); Conv2d: the flattened kernel's rows have norm
    sqrt(2) (ReLU gain); all biases zero; other modules untouched."""
    torch.manual_seed(0)
    lin, conv, norm = torch.nn.Linear(16, 8), torch.nn.Conv2d(3, 4, 3), torch.nn.LayerNorm(5)
    norm.weight.data.fill_(3.0)
    for m in (lin, conv, norm):
        orthogonal_init(m)
    torch.testing.assert_close(lin.weight @ lin.weight.T, torch.eye(8), atol=1e-5, rtol=0)
    w = conv.weight.reshape(4, -1)
    torch.testing.assert_close(w @ w.T, 2.0 * torch.eye(4), atol=1e-5, rtol=0)
    assert not lin.bias.any() and not conv.bias.any()
    assert torch.equal(norm.weight, torch.full((5,), 3.0))


def test_encoder_equals_the_convnet_on_pixels_over_255_minus_half():
    """Encoder(x) = convnet(x / 255 - 0.5) with the convolutions and strides of its size, ReLU after each."""
    torch.manual_seed(0)
    for size, strides in (("lite", (2, 2, 2, 1)), ("paper", (2, 1, 1, 1))):
        enc = Encoder(size, in_channels=3, image_size=36)
        x = torch.randint(0, 256, (2, 3, 36, 36), dtype=torch.uint8)
        h = x.float() / 255.0 - 0.5
        for conv, stride in zip(enc.convnet[0::2], strides):
            assert conv.stride == (stride, stride) and conv.kernel_size == (3, 3) and conv.out_channels == 32
            h = torch.relu(torch.nn.functional.conv2d(h, conv.weight, conv.bias, stride))
        torch.testing.assert_close(enc(x), h.flatten(1), rtol=1e-4, atol=1e-5)
        assert enc.out_dim == h[0].numel()
    with pytest.raises(ValueError, match="unknown encoder size 'huge'"):
        Encoder("huge")


def test_encoder_keeps_leading_batch_dims():
    """pixels [T, B, C, H, W] -> features [T, B, F], each frame as if encoded alone."""
    torch.manual_seed(0)
    enc = Encoder("lite", in_channels=3, image_size=36)
    x = torch.randint(0, 256, (2, 3, 3, 36, 36), dtype=torch.uint8)
    out = enc(x)
    assert out.shape == (2, 3, enc.out_dim)
    torch.testing.assert_close(out[1, 2], enc(x[1, 2:3])[0], rtol=1e-5, atol=1e-6)


def test_actor_is_tanh_of_the_mlp_on_a_50_d_layernorm_tanh_trunk():
    """Actor(h) = tanh(MLP(tanh(LayerNorm(Linear(h))))), Linear to 50, MLP hidden-hidden-A."""
    torch.manual_seed(0)
    actor = Actor(6, 3, hidden=16)
    h = torch.randn(5, 6)
    lin = actor.trunk[0]
    assert lin.out_features == 50 and actor.trunk[1].normalized_shape == (50,)
    z = torch.tanh(torch.nn.functional.layer_norm(h @ lin.weight.T + lin.bias, (50,)))
    p = actor.policy
    z = torch.relu(p[0](z))
    z = torch.relu(p[2](z))
    torch.testing.assert_close(actor(h), torch.tanh(p[4](z)), rtol=1e-5, atol=1e-6)
    assert [m.out_features for m in p if isinstance(m, torch.nn.Linear)] == [16, 16, 3]


def test_twin_critic_writes_min_of_two_independent_heads_and_both_heads():
    """TwinCritic(h, a) = (min(Q1, Q2) [B, 1], [Q1, Q2] [B, 2]), each head an MLP of
    [trunk(h), a]; the two heads start from different weights."""
    torch.manual_seed(0)
    critic = TwinCritic(6, 2, hidden=16)
    h, a = torch.randn(7, 6), torch.rand(7, 2) * 2 - 1
    q_min, heads = critic(h, a)
    x = torch.cat([critic.trunk(h), a], -1)
    q1, q2 = critic.q1(x), critic.q2(x)
    torch.testing.assert_close(heads, torch.cat([q1, q2], -1))
    torch.testing.assert_close(q_min, torch.minimum(q1, q2))
    assert q_min.shape == (7, 1) and heads.shape == (7, 2)
    assert not torch.equal(q1, q2)
    assert critic.heads() == [critic.q1, critic.q2]


def test_random_shift_offsets_are_uniform_on_minus_4_to_4_per_image():
    """RandomShift(4): each image's (dx, dy) = randint(0, 9, (B, 2)) - 4 from the generator, column 0
    horizontal; the shifted image is the replicate-padded crop at that offset."""
    b, h = 200, 12
    x = torch.arange(h * h, dtype=torch.int32).reshape(1, 1, h, h).expand(b, 2, h, h).contiguous()
    out = RandomShift(4)(x, torch.Generator().manual_seed(9))
    shift = torch.randint(0, 9, (b, 2), generator=torch.Generator().manual_seed(9)) - 4
    for i in range(b):
        dx, dy = int(shift[i, 0]), int(shift[i, 1])
        rows = [min(max(r + dy, 0), h - 1) for r in range(h)]
        cols = [min(max(c + dx, 0), h - 1) for c in range(h)]
        expected = x[i][:, rows][:, :, cols]
        assert torch.equal(out[i], expected), i
    assert set(shift.flatten().tolist()) == set(range(-4, 5))


def test_agent_modules_wire_pixels_features_action_and_q_keys():
    """make_agent_modules: the encoder pixels -> features, the actor features -> action, the critic
    (features, action) -> state_action_value, state_action_value_heads; feature_dim the encoder's."""
    torch.manual_seed(0)
    m = make_agent_modules(3, "lite", in_channels=9, image_size=84, hidden=16)
    assert m.encoder.in_keys == ["pixels"] and m.encoder.out_keys == ["features"]
    assert m.actor.in_keys == ["features"] and m.actor.out_keys == ["action"]
    assert m.critic.in_keys == ["features", "action"]
    assert m.critic.out_keys == ["state_action_value", "state_action_value_heads"]
    assert m.feature_dim == 32 * 7 * 7 == m.encoder.module.out_dim
    assert m.actor.module.policy[-1].out_features == 3 and m.actor.module.policy[0].out_features == 16
    small = make_agent_modules(2, "lite", in_channels=3, image_size=36, hidden=8)
    assert small.encoder.module.convnet[0].in_channels == 3 and small.feature_dim == 32 * 1 * 1
    assert math.isclose(small.critic.module.q1[0].in_features, 50 + 2)


def test_defaults_are_the_cpu_presets_lite_encoder_on_84px_9_channels_pad_4_and_1024_wide_critic():
    """Encoder() is the lite encoder (1,568 features) on 9x84x84; RandomShift() pads 4 pixels (the
    reference's); make_agent_modules(A) builds that encoder and a critic whose both heads are 1024 wide."""
    assert Encoder().out_dim == 1568 and Encoder().convnet[0].in_channels == 9
    assert RandomShift().pad == 4
    torch.manual_seed(0)
    m = make_agent_modules(4)
    assert m.feature_dim == 1568 and m.encoder.module.convnet[0].in_channels == 9
    assert m.critic.module.q1[0].out_features == m.critic.module.q2[0].out_features == 1024
    assert m.actor.module.policy[0].out_features == 1024
