"""bf16 autocast computes the same update as fp32: on a fixed batch and the same weights, every loss
and the intrinsic reward within 2%, and one update moves each network's weights in the same direction
(cosine similarity of the parameter deltas above 0.99), at the cpu preset's sizes (lite encoder,
1024-wide MLPs, batch 128). Master weights, optimizer state, targets and rewards stay fp32.

The weights are those after 10 fp32 updates on the batch: at a fresh init the critic's Q is about
0.03, a near cancellation of its last layer's terms, and bf16 moves the actor loss by 3% (9e-4)."""

import copy

import pytest
import torch
from tensordict import TensorDict

from iscm_torchrl.networks import make_agent_modules
from iscm_torchrl.objectives import CuriosityDDPG, ICMLoss, ISCMLoss
from iscm_torchrl.trainer.build import resolve_precision

A, B = 4, 128
WARM_UPDATES = 10


def batch():
    g = torch.Generator().manual_seed(0)
    # smooth images (a gradient plus noise), as camera frames are, not uniform noise
    base = torch.linspace(0, 200, 84)[None, None, :, None] + torch.linspace(0, 50, 84)[None, None, None, :]
    px = lambda: (base + 20 * torch.rand(B, 9, 84, 84, generator=g)).clamp(0, 255).to(torch.uint8)  # noqa: E731
    spectrogram = -torch.ones(B, 3, 32, 32)
    spectrogram[: B // 4, :, :6, :6] = torch.rand(B // 4, 3, 6, 6, generator=g)
    return TensorDict({"pixels": px(), "action": torch.rand(B, A, generator=g) * 2 - 1, "spectrogram": spectrogram,
                       ("next", "pixels"): px(), ("next", "reward"): torch.randn(B, 1, generator=g),
                       ("next", "done"): torch.zeros(B, 1, dtype=torch.bool),
                       ("next", "terminated"): torch.zeros(B, 1, dtype=torch.bool),
                       "steps_to_next_obs": torch.full((B, 1), 2)}, batch_size=[B])


def flat(module):
    return torch.cat([p.detach().flatten() for p in module.parameters()])


@pytest.mark.parametrize("kind", ["icm", "iscm", "iscm_reg"])
def test_bf16_update_matches_fp32(kind):
    torch.manual_seed(0)
    modules = make_agent_modules(A, "lite", hidden=1024)
    cls = ICMLoss if kind == "icm" else ISCMLoss
    kwargs = {} if kind == "icm" else {"mode": "regressor" if kind == "iscm_reg" else "discriminator"}
    curiosity = cls(modules.feature_dim, A, hidden=1024, **kwargs)
    data = batch()
    warm = CuriosityDDPG(modules, curiosity, precision="fp32", seed=2)
    for _ in range(WARM_UPDATES):  # weights of a network in training, not at its init, where Q ~ 0.02 is noise
        warm(data)
    runs = {}
    for precision in ("fp32", "bf16"):
        m, c = copy.deepcopy((modules, curiosity))
        up = CuriosityDDPG(m, c, precision=precision, seed=1)
        nets = {"encoder": m.encoder, "actor": m.actor, "critic": m.critic, "curiosity": c}
        before = {k: flat(v) for k, v in nets.items()}
        torch.manual_seed(7)
        out = up(data)
        runs[precision] = (out, {k: flat(v) - before[k] for k, v in nets.items()})
        for p in up.parameters():
            assert p.dtype == torch.float32  # master weights
    (ref, ref_delta), (fast, fast_delta) = runs["fp32"], runs["bf16"]
    for key in [k for k in ref.keys() if k.startswith("loss_")] + ["intrinsic_reward"]:
        assert fast[key].item() == pytest.approx(ref[key].item(), rel=0.02, abs=1e-4), key
    for name, delta in ref_delta.items():
        cos = torch.nn.functional.cosine_similarity(delta, fast_delta[name], dim=0).item()
        assert cos > 0.99, (name, cos)


def test_precision_resolves_to_what_the_machine_has():
    flags = open("/proc/cpuinfo").read()
    expect = "bf16" if ("avx512_bf16" in flags or "amx_bf16" in flags) else "fp32"
    assert resolve_precision("bf16", "cpu") == expect
    assert resolve_precision("fp32", "cpu") == "fp32"
    with pytest.raises(ValueError, match="unknown precision 'fp16'; allowed: fp32, bf16"):
        CuriosityDDPG(make_agent_modules(A, "lite", hidden=8), None, stage="finetune", precision="fp16")
