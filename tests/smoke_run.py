"""What a finished trainer run at the smoke preset must hold: its stages, frames, updates, checkpoints,
evaluations, provenance and the logs of each stage (shared by the trainer's smoke test and the README's
sweep commands' tests, which run ICM, ISCM and DDPG at this preset)."""

import json
from pathlib import Path

import pytest
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

from iscm_torchrl.study.variants import AGENT_STAGES


def preset(name: str) -> dict:
    """The preset ``name`` as the trainer composes it (a preset file sets only what differs from its base)."""
    with initialize_config_module("iscm_torchrl.configs", version_base="1.3"):
        cfg = compose("config", overrides=[f"preset={name}"])
    return OmegaConf.to_container(cfg.preset, resolve=True, enum_to_str=True)


SMOKE = preset("smoke")


def read_csv(path: Path) -> list[tuple[int, float]]:
    """A TorchRL CSV log's ``frames,value`` lines."""
    return [(int(a), float(b)) for a, b in (ln.split(",") for ln in path.read_text().splitlines() if ln)]


def check_smoke_run(run_dir: Path, agent: str) -> None:
    """``run_dir`` holds ``agent``'s whole run at the smoke preset, started once."""
    summary = json.loads((run_dir / "summary.json").read_text())
    stages = list(AGENT_STAGES[agent])
    assert sorted(summary) == sorted(stages)
    for stage in stages:
        frames = SMOKE["pretrain_frames"] if stage == "pretrain" else SMOKE["finetune_frames"]
        assert summary[stage]["frames"] == frames
        # one update every update_every frames once the random frames are in: at 100, 102, ..., frames
        start, every = SMOKE["init_random_frames"], SMOKE["update_every"]
        assert summary[stage]["updates"] == (frames - start) // every + 1
        assert (run_dir / "checkpoints" / f"{stage}_final.pt").exists()
        evals = read_csv(run_dir / "logs" / stage / "scalars" / "eval" / "return.csv")
        assert evals[-1] == (frames, pytest.approx(summary[stage]["final_return"]))
        assert summary[stage]["best_return"] == pytest.approx(max(v for _, v in evals))
    assert (run_dir / "config.yaml").exists()
    starts = json.loads((run_dir / "provenance.json").read_text())
    assert len(starts) == 1 and starts[0]["commit"] and "cores" in starts[0]["machine"]
    if not agent.startswith("ddpg"):
        # Pre-training logs the extrinsic reward of every episode (6 episodes of 50 steps) but never uses it.
        episodes = SMOKE["pretrain_frames"] // 50
        train = run_dir / "logs" / "pretrain" / "scalars" / "train"
        assert len(read_csv(train / "episode_reward.csv")) == episodes
        assert (train / "intrinsic_reward.csv").exists()
        explore = run_dir / "logs" / "pretrain" / "scalars" / "explore"
        for name in ("impacts", "cube_displacement", "sound_fraction"):  # one value per episode
            values = [v for _, v in read_csv(explore / f"{name}.csv")]
            assert len(values) == episodes and min(values) >= 0
        assert max(v for _, v in read_csv(explore / "sound_fraction.csv")) <= 1
    if agent.startswith("iscm"):
        assert (run_dir / "logs" / "pretrain" / "scalars" / "train" / "loss_crossmodal.csv").exists()
    last = stages[-1]
    for name in ("q_value", "action_saturation"):  # the fidelity diagnostics, logged every log_every frames
        assert (run_dir / "logs" / last / "scalars" / "train" / f"{name}.csv").exists()
    assert "start" in summary[last]["q_value"]
