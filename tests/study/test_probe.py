"""probe: the pieces of the table and its refusals of run directories (the README command runs in
test_readme_train.py; the type and range refusals in test_bad_input.py)."""

import subprocess
import sys

import torch
from tensordict import TensorDict

from iscm_torchrl.study.probe import action_depth, n_step_batch, table

PY = sys.executable


def run(*args):
    return subprocess.run([PY, "-m", "iscm_torchrl.probe", *args], capture_output=True, text=True, timeout=300)


def test_n_step_batch_pairs_each_step_with_the_observation_n_steps_on():
    steps = TensorDict({"pixels": torch.arange(5.0)[:, None], "action": torch.arange(5.0)[:, None],
                        ("next", "pixels"): torch.arange(1.0, 6.0)[:, None]}, batch_size=[5])
    batch = n_step_batch(steps, 2)
    assert batch["pixels"].squeeze(-1).tolist() == [0, 1, 2, 3]
    assert batch["next", "pixels"].squeeze(-1).tolist() == [2, 3, 4, 5]  # o_{t+2}
    assert n_step_batch(steps, 1)["next", "pixels"].squeeze(-1).tolist() == [1, 2, 3, 4, 5]
    assert steps["next", "pixels"].squeeze(-1).tolist() == [1, 2, 3, 4, 5]  # the episode is not changed


def test_action_depth_is_the_saturated_fraction_and_the_mean_tanh_derivative():
    saturation, tanh_grad = action_depth(torch.tensor([[1.0, 0.0], [-0.96, 0.5]]))
    assert saturation == 0.5  # 1.0 and -0.96 lie within 0.05 of a bound
    assert abs(tanh_grad - (0.0 + 1.0 + (1 - 0.96 ** 2) + 0.75) / 4) < 1e-6
    deep = torch.tanh(torch.tensor([7.3, -9.0]))  # pre-tanh 7.3 and beyond: tanh' 1.8e-6 and less
    assert 0 <= action_depth(deep)[1] < 2e-6


def test_table_has_a_row_a_behaviour_with_nan_where_nothing_was_heard():
    row = dict(transitions=49, sound=0, dynamics=0.5, dynamics_sound=float("nan"), dynamics_silent=0.5, l_c=0.001,
               crossmodal=0.0, reward=0.5, q=23.0, saturation=1.0, tanh_grad=1.8e-6)
    lines = table([{"behaviour": "policy", **row}, {"behaviour": "random", **row, "sound": 3}]).splitlines()
    assert lines[0].startswith("| behaviour | transitions |") and lines[1].count("---") == 12
    assert lines[2] == "| policy | 49 | 0 | 0.500 | nan | 0.500 | 0.001 | 0.000 | 0.500 | 23.00 | 1.00 | 1.8e-06 |"
    assert lines[3].startswith("| random | 49 | 3 |")


def test_probe_bad_input_is_one_line_and_exit_2(tmp_path):
    r = run(f"run={tmp_path}")
    assert r.returncode == 2 and "not a run directory" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    (tmp_path / "config.yaml").write_text("agent:\n  curiosity: none\n")
    r = run(f"run={tmp_path}")
    assert r.returncode == 2 and "no curiosity model to probe" in r.stderr
    (tmp_path / "config.yaml").write_text("agent:\n  curiosity: iscm\n")
    r = run(f"run={tmp_path}")
    assert r.returncode == 2 and "no finished pre-training" in r.stderr and "Traceback" not in r.stderr
    r = run(f"run={tmp_path}", "episodes=0")
    assert r.returncode == 2 and "episodes must be a whole number >= 1" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["config.yaml"]  # nothing created
