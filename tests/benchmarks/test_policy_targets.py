"""benchmarks/policy_targets.py on a made-up pre-training run: a policy whose actions sit at a known
corner gives that corner's targets and full saturation."""

import shutil
import subprocess
import sys
from pathlib import Path

import torch

from iscm_torchrl.networks import make_agent_modules

ROOT = Path(__file__).resolve().parents[2]


def test_a_policy_at_a_corner_targets_the_corner(tmp_path):
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    shutil.copy(ROOT / "results" / "arm_explore" / "icm" / "seed0" / "config.yaml", run / "config.yaml")
    modules = make_agent_modules(4, "lite", hidden=1024)
    last = modules.actor.module.policy[-1]
    with torch.no_grad():  # actions (+1, -1, +1, *): far, right, top
        last.weight.zero_()
        last.bias.copy_(torch.tensor([20.0, -20.0, 20.0, 0.0]))
    state = {"modules": {"encoder": modules.encoder.state_dict(), "actor": modules.actor.state_dict()}}
    torch.save(state, run / "checkpoints" / "pretrain_final.pt")
    r = subprocess.run([sys.executable, "benchmarks/policy_targets.py", str(run)], cwd=ROOT, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    (row,) = [line for line in r.stdout.splitlines() if line.startswith(f"| {run}")]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1:4] == ["0.70 +- 0.00", "-0.35 +- 0.00", "0.15 +- 0.00"]
    assert cells[4] == "0.75"  # three of four components at a bound; the gripper at 0
