"""EpisodeStats: per-episode impacts, cube displacement, sound fraction and tool height across batches."""

import torch
from tensordict import TensorDict

from iscm_torchrl.trainer.episode_stats import EpisodeStats


def _batch(impulse, sound, done, displacement):
    """A collector-like batch [N, T] with C=2 cubes, S=3 substeps and 2 stacked sound events."""
    n, t = done.shape
    return TensorDict({"next": {
        "impact_impulse": impulse, "sound_event": torch.stack([~sound, sound], -1), "done": done.unsqueeze(-1),
        "cube_displacement": displacement}}, batch_size=[n, t])


def test_statistics_of_episodes_that_end_inside_and_across_batches():
    n, t, c, s = 2, 4, 2, 3
    impulse = torch.zeros(n, t, c, s)
    impulse[0, 0, 0, 1] = 0.01   # env 0: an impact at step 0 on cube 0
    impulse[0, 1, :, 2] = 0.02   # env 0: both cubes at step 1 -> 2 cube-steps
    impulse[1, 3, 1, 0] = 0.005  # env 1: one at step 3
    sound = torch.tensor([[True, True, False, False], [False, False, False, True]])
    done = torch.tensor([[False, True, False, False], [False, False, False, False]])
    displacement = torch.arange(n * t * c, dtype=torch.float32).reshape(n, t, c)
    stats = EpisodeStats()
    out = stats.update(_batch(impulse, sound, done, displacement))
    # Env 0's first episode ended at step 1: 3 impact cube-steps, sound in 2 of 2 steps.
    assert out == {"impacts": [3.0], "cube_displacement": [float(displacement[0, 1].sum())],
                   "sound_fraction": [1.0]}
    # The next batch ends both envs' episodes at its first step; env 1's began in the first batch.
    impulse2 = torch.zeros(n, 1, c, s)
    impulse2[1, 0, 0, 0] = 0.01
    out = stats.update(_batch(impulse2, torch.tensor([[False], [True]]), torch.tensor([[True], [True]]),
                              torch.ones(n, 1, c)))
    assert out["impacts"] == [0.0, 2.0]  # env 0's second episode: steps 2, 3 and this one, no impact
    assert out["sound_fraction"] == [0.0, 2 / 5]
    assert out["cube_displacement"] == [2.0, 2.0]


def test_no_impulse_keys_no_statistics():
    td = TensorDict({"next": {"done": torch.ones(1, 2, 1, dtype=torch.bool)}}, batch_size=[1, 2])
    assert EpisodeStats().update(td) == {}


def test_tool_height_is_the_mean_over_the_episodes_steps_across_batches():
    n, t, c, s = 1, 3, 2, 3
    done = torch.tensor([[False, False, True]])
    batch = _batch(torch.zeros(n, t, c, s), torch.zeros(n, t, dtype=torch.bool), done, torch.zeros(n, t, c))
    batch["next", "tcp_height"] = torch.tensor([[0.10, 0.04, 0.07]])
    stats = EpisodeStats()
    assert stats.update(batch)["tool_height"] == [torch.tensor([0.10, 0.04, 0.07]).double().mean().item()]
    batch["next", "tcp_height"] = torch.tensor([[0.02, 0.02, 0.08]])
    assert abs(stats.update(batch)["tool_height"][0] - 0.04) < 1e-9  # a new episode: its own steps only
