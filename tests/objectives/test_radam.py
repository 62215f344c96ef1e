"""FusedRAdam is torch.optim.RAdam: the same parameters, moments and state dict, to float rounding,
with its rectified steps (from the 6th on) in PyTorch's fused Adam kernel."""

import copy

import pytest
import torch

from iscm_torchrl.networks import make_agent_modules
from iscm_torchrl.objectives import CuriosityDDPG, FusedRAdam

RTOL, ATOL = 1e-5, 1e-7


def net():
    torch.manual_seed(0)
    return torch.nn.Sequential(torch.nn.Linear(20, 64), torch.nn.LayerNorm(64), torch.nn.ReLU(), torch.nn.Linear(64, 3))


def train(model, opt, steps, seed=1):
    g = torch.Generator().manual_seed(seed)
    for _ in range(steps):
        x = torch.randn(32, 20, generator=g)
        opt.zero_grad()
        model(x).sub(1).pow(2).mean().backward()
        opt.step()


def assert_same(a, b):
    for p, q in zip(a.parameters(), b.parameters(), strict=True):
        assert torch.allclose(p, q, rtol=RTOL, atol=ATOL), (p - q).abs().max()


@pytest.mark.parametrize("eps", [1e-8, 1e-4])  # a large eps makes a wrong eps' show
def test_fused_radam_takes_torch_radams_steps(monkeypatch, eps):
    ref, ours = net(), net()
    start = copy.deepcopy(ref)
    torch_opt = torch.optim.RAdam(ref.parameters(), lr=1e-2, eps=eps)
    fused_opt = FusedRAdam(ours.parameters(), lr=1e-2, eps=eps)
    calls = []
    fused_adam = torch._fused_adam_
    monkeypatch.setattr(torch, "_fused_adam_", lambda *a, **k: calls.append(k["lr"]) or fused_adam(*a, **k))
    train(ref, torch_opt, 30)
    train(ours, fused_opt, 30)
    assert len(calls) == 25  # steps 6..30 fused; steps 1..5 are RAdam's momentum-SGD steps
    assert all(lr < 1e-2 for lr in calls)  # the rectification factor scales the rate below lr
    assert_same(ref, ours)
    assert not torch.allclose(ref[0].weight, start[0].weight)  # they moved, and moved alike
    for key in ("exp_avg", "exp_avg_sq", "step"):
        for p, q in zip(ref.parameters(), ours.parameters(), strict=True):
            a, b = torch_opt.state[p][key], fused_opt.state[q][key]
            assert torch.allclose(a, b, rtol=RTOL, atol=1e-6 * a.abs().max().item()), (key, (a - b).abs().max())


def test_state_dicts_move_between_torch_radam_and_fused_radam():
    """A checkpoint of either optimizer goes on in the other (both directions), in and across the
    switch to the rectified steps."""
    for before in (3, 10):
        a, b = net(), net()
        opt_a = torch.optim.RAdam(a.parameters(), lr=1e-2)
        train(a, opt_a, before)
        b.load_state_dict(a.state_dict())
        opt_b = FusedRAdam(b.parameters(), lr=1e-2)
        opt_b.load_state_dict(copy.deepcopy(opt_a.state_dict()))  # (load_state_dict keeps the tensors)
        train(a, opt_a, 8, seed=2)
        train(b, opt_b, 8, seed=2)
        assert_same(a, b)
        back = torch.optim.RAdam(b.parameters(), lr=1e-2)
        back.load_state_dict(copy.deepcopy(opt_b.state_dict()))
        train(a, opt_a, 4, seed=3)
        train(b, back, 4, seed=3)
        assert_same(a, b)


@pytest.mark.parametrize("case", ["weight_decay", "maximize", "channels_last_state"])
def test_what_the_fused_kernel_cannot_do_takes_torch_radams_step(case):
    """Weight decay, maximize, and moments laid out otherwise than their weight (a checkpoint of a
    contiguous model loaded into a channels-last one): torch's own step, the same numbers."""
    def conv():
        torch.manual_seed(0)
        return torch.nn.Sequential(torch.nn.Conv2d(3, 8, 3), torch.nn.Flatten(), torch.nn.LazyLinear(3))
    kwargs = {"weight_decay": {"weight_decay": 0.5}, "maximize": {"maximize": True}}.get(case, {})
    models = []
    for cls in (torch.optim.RAdam, FusedRAdam):
        model = conv()
        model(torch.zeros(1, 3, 8, 8))
        opt = cls(model.parameters(), lr=1e-2, **kwargs)
        g = torch.Generator().manual_seed(1)
        for step in range(12):
            if case == "channels_last_state" and step == 6:
                model[0].to(memory_format=torch.channels_last)  # the weight, not its moments
            x = torch.randn(4, 3, 8, 8, generator=g)
            opt.zero_grad()
            model(x).sub(1).pow(2).mean().backward()
            opt.step()
        models.append(model)
    if case == "channels_last_state":
        assert not models[1][0].weight.is_contiguous()
    assert_same(*models)


def test_curiosity_ddpg_chooses_its_radam_step():
    modules = make_agent_modules(4, "lite", hidden=8)
    fused = CuriosityDDPG(modules, None, stage="finetune")
    assert {type(o) for o in fused.optimizers.values()} == {FusedRAdam}
    foreach = CuriosityDDPG(modules, None, stage="finetune", radam="foreach")
    assert {type(o) for o in foreach.optimizers.values()} == {torch.optim.RAdam}
    with pytest.raises(ValueError, match="unknown radam step 'adam'; allowed: fused, foreach"):
        CuriosityDDPG(modules, None, stage="finetune", radam="adam")
