"""The study: one multirun over seeds and agents, skipping finished runs; bad input."""

import json
import subprocess
import sys

from hydra import compose, initialize_config_module

from iscm_torchrl.study import AGENT_STAGES, run_dir, run_state, train_command
from iscm_torchrl.trainer.runner import stages_for

PY = sys.executable


def study(*args, timeout=600):
    return subprocess.run([PY, "-m", "iscm_torchrl.study", "progress=false", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_study_runs_each_seed_then_skips_what_is_done(tmp_path):
    args = ("preset=smoke", "seeds=2", "agents=[ddpg]", f"root={tmp_path}", f"results={tmp_path / 'results'}")
    r = study(*args)
    assert r.returncode == 0, r.stderr[-2000:]
    for seed in (0, 1):
        path = run_dir(tmp_path, "smoke", "ddpg", seed)
        assert json.loads((path / "summary.json").read_text())["finetune_scratch"]["frames"] == 200
        assert run_state(path, "ddpg", tmp_path / "nowhere") == "done"
        assert (tmp_path / "results" / "smoke" / "ddpg" / f"seed{seed}" / "summary.json").exists()  # exported
    before = (run_dir(tmp_path, "smoke", "ddpg", 0) / "provenance.json").read_text()
    r = study(*args)
    assert r.returncode == 0 and "ddpg seed 1: done" in r.stdout
    assert (run_dir(tmp_path, "smoke", "ddpg", 0) / "provenance.json").read_text() == before
    assert "Launching" not in r.stdout + r.stderr  # nothing left to run: the trainer is not started


def test_run_state_new_partial_done(tmp_path):
    path, exported = run_dir(tmp_path, "cpu", "iscm", 0), run_dir(tmp_path / "results", "cpu", "iscm", 0)
    assert run_state(path, "iscm", exported) == "new"
    path.mkdir(parents=True)
    (path / "config.yaml").write_text("{}")
    (path / "summary.json").write_text(json.dumps({"pretrain": {}}))
    assert run_state(path, "iscm", exported) == "partial"
    (path / "summary.json").write_text(json.dumps({s: {} for s in ("pretrain", "finetune_full", "finetune_pr")}))
    assert run_state(path, "iscm", exported) == "done"


def test_run_state_of_a_run_this_machine_lost_is_its_exports(tmp_path):
    path, exported = run_dir(tmp_path, "cpu", "iscm", 0), run_dir(tmp_path / "results", "cpu", "iscm", 0)
    exported.mkdir(parents=True)
    (exported / "config.yaml").write_text("{}")
    (exported / "summary.json").write_text(json.dumps({"pretrain": {}}))
    assert run_state(path, "iscm", exported) == "partial"  # the trainer restores it and goes on
    (exported / "summary.json").write_text(json.dumps({s: {} for s in ("pretrain", "finetune_full", "finetune_pr")}))
    assert run_state(path, "iscm", exported) == "done"
    path.mkdir(parents=True)  # a run directory of this machine is what the trainer resumes
    (path / "config.yaml").write_text("{}")
    assert run_state(path, "iscm", exported) == "partial"


def test_dry_run_names_the_trainer_multirun_seed_outermost(tmp_path):
    r = study("preset=smoke", "seeds=3", f"root={tmp_path}", "dry_run=true")
    assert r.returncode == 0, r.stderr
    command = r.stdout.strip().splitlines()[-1]
    assert "iscm_torchrl.train -m seed=0,1,2 agent=ddpg,ddpg_enc,icm,iscm,iscm_reg preset=smoke" in command
    assert "resume=true" in command and not list(tmp_path.iterdir())


def test_bad_study_input_is_one_line_and_exit_2(tmp_path):
    for args, word in ((["seeds=0"], "seeds"), (["seeds=abc"], "seeds"), (["agents=[iscm,sac]"], "agents"),
                       (["agents=iscm"], "agents"), (["preset=huge"], "preset")):
        r = study(*args, f"root={tmp_path}")
        assert r.returncode == 2 and word in r.stderr and "Traceback" not in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1


def test_the_study_trains_the_stages_of_every_variant_at_every_preset():
    """The trainer config the study's command composes for each agent trains exactly the agent's
    stages, also at the cpu preset, whose main job fine-tunes from the encoder alone."""
    with initialize_config_module("iscm_torchrl.configs", version_base="1.3"):
        for preset in ("cpu", "smoke", "round3", "round4"):
            study = compose("study", overrides=[f"preset={preset}", f"agents=[{','.join(AGENT_STAGES)}]"])
            command = train_command(study)
            fixed = [a for a in command[command.index("-m", 2) + 1:] if "=" in a and not a.startswith(
                ("seed=", "agent=", "run_dir=", "export_dir=", "hydra"))]
            assert "preset.finetune_inits=[full,pr]" in fixed
            for agent, stages in AGENT_STAGES.items():
                assert stages_for(compose("config", overrides=[*fixed, f"agent={agent}"])) == list(stages), agent
