"""Every other command of the README and its pages (set-up, tests, trainer, sweeps, study, report,
record) run as they write it.

The commands are read from README.md and the docs pages it links (``tests/docs_text.py``; bash
blocks, ``\\`` continuations joined, ``&&`` chains split, and inline code in the prose), so the tests
follow their text;
:func:`test_every_readme_command_has_a_test` fails on a README command that no test here or in
``tests/commands/test_commands.py`` (demo, listen) runs. Each command runs in a subprocess with the repo's
virtualenv, from a scratch directory standing for the repo root, so what it writes under ``runs/``,
``results/`` and ``docs/`` lands there and never in the repository. The settings are the smallest
that still exercise a command: ``preset=smoke`` in place of the README's preset, one or two values
in place of a sweep's list, and ``progress=false`` appended, with ``threads=1`` for the trainer's
commands (two threads on two busy cores made a smoke run several times slower; the study sets
``threads=1`` itself at ``jobs=2``).

The README's three trainer commands run at the smoke preset with their own preset's fine-tunings
(``preset.finetune_inits``), so the quick start's main job and the Training section's command (the
cpu preset: ``init=pr`` alone) compose to the very same trainer config, the first look ``preset=smoke``
(both fine-tunings) to another: each is composed with hydra's ``--cfg=job``, and a config trained
already in this module is not trained twice; the test checks the run that config made.
"""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path

import matplotlib
import pytest
import yaml

from iscm_torchrl.study.variants import AGENT_STAGES
from tests.docs_text import README, REPO, TEXT
from tests.smoke_run import SMOKE, check_smoke_run
from tests.smoke_run import preset as composed_preset

VENV_PYTHON = REPO / ".venv" / "bin" / "python"
PY = str(VENV_PYTHON) if VENV_PYTHON.exists() else sys.executable
TIMEOUT = 1200
SMALL = {"threads": "1", "progress": "false"}  # appended to the trainer's commands


# -- the README's commands ------------------------------------------------------------------------
def readme_shell_commands() -> list[str]:
    """Every shell command the README shows, in order, each once: the lines of bash blocks
    (continuations joined, comments dropped, ``&&`` chains split) and inline code in the prose
    that starts with a program (``.venv/bin/python``, ``python``, ``bash``, ``pip``)."""
    found = []
    for block in re.findall(r"^```bash\n(.*?)^```", TEXT, re.S | re.M):
        for line in block.replace("\\\n", " ").splitlines():
            found += line.partition(" #")[0].split("&&")
    prose = re.sub(r"^```.*?^```", "", TEXT, flags=re.S | re.M)
    found += [span for span in re.findall(r"`([^`\n]+)`", prose)
              if span.split()[0] in (".venv/bin/python", "python", "bash", "pip")]
    out = []
    for command in found:
        command = " ".join(command.split())
        if command and command not in out:
            out.append(command)
    return out


COMMANDS = readme_shell_commands()


def module_of(command: str) -> str | None:
    args = shlex.split(command)
    return args[2] if args[0] == ".venv/bin/python" and args[1] == "-m" else None


def trainer(command: str, *, multirun: bool, launcher: str | None = None) -> bool:
    args = shlex.split(command)
    if module_of(command) != "iscm_torchrl.train" or ("-m" in args[3:]) != multirun:
        return False
    return next((a.split("=", 1)[1] for a in args if a.startswith("hydra/launcher=")), None) == launcher


SETUP = [c for c in COMMANDS if c == "bash scripts/setup.sh"]
PYTEST = [c for c in COMMANDS if module_of(c) == "pytest"]
PIP = [c for c in COMMANDS if c.startswith("pip install ")]
TRAIN = [c for c in COMMANDS if trainer(c, multirun=False)]
SWEEP = [c for c in COMMANDS if trainer(c, multirun=True)]
SLURM = [c for c in COMMANDS if trainer(c, multirun=True, launcher="slurm")]
SLURM_LOCAL = [c for c in COMMANDS if trainer(c, multirun=True, launcher="slurm_local")]
STUDY = [c for c in COMMANDS if module_of(c) == "iscm_torchrl.study"]
REPORT = [c for c in COMMANDS if module_of(c) == "iscm_torchrl.report"]
RECORD = [c for c in COMMANDS if module_of(c) == "iscm_torchrl.record"]
PROBE = [c for c in COMMANDS if module_of(c) == "iscm_torchrl.probe"]
ELSEWHERE = [c for c in COMMANDS if module_of(c) in ("iscm_torchrl.demo", "iscm_torchrl.listen")]  # test_commands.py
LINT = [c for c in COMMANDS if c.startswith(".venv/bin/ruff ")]  # test_commands.py


def test_every_readme_command_has_a_test():
    groups = [SETUP, PYTEST, PIP, TRAIN, SWEEP, SLURM, SLURM_LOCAL, STUDY, REPORT, RECORD, PROBE, ELSEWHERE, LINT]
    covered = [c for group in groups for c in group]
    assert sorted(covered) == sorted(COMMANDS), f"README commands no test runs: {set(COMMANDS) - set(covered)}"
    # The README's commands as this module expects them (one of each, three trainer runs).
    assert all(len(g) == 1 for g in (SETUP, PYTEST, PIP, SWEEP, SLURM, SLURM_LOCAL, STUDY, RECORD, PROBE, LINT))
    assert len(REPORT) == 2 and sum("page=" in c for c in REPORT) == 1  # round 2's page, and round 3's
    assert len(TRAIN) == 3 and ".venv/bin/python -m iscm_torchrl.train preset=smoke" in TRAIN


# -- running them ---------------------------------------------------------------------------------
def edit(command: str, **values: str | None) -> str:
    """``command`` with the arguments ``key=value`` of ``values`` set: an argument already there gets
    the new value in place (hydra refuses an override given twice; None removes it), the others are
    appended."""
    args = shlex.split(command)
    for key, value in values.items():
        at = [i for i, a in enumerate(args) if a.split("=", 1)[0] == key]
        if at and value is None:
            del args[at[0]]
        elif at:
            args[at[0]] = f"{key}={value}"
        elif value is not None:
            args.append(f"{key}={value}")
    return shlex.join(args)


def value(command: str, key: str) -> str:
    return next(a.split("=", 1)[1] for a in shlex.split(command) if a.split("=", 1)[0] == key)


def argv(command: str) -> list[str]:
    args = shlex.split(command)
    if args[0] == ".venv/bin/python":
        return [PY, *args[1:]]
    if args[0] == "pip":
        return [PY, "-m", "pip", *args[1:]]
    return args


def run(command: str, cwd: Path, *extra: str, timeout: float = TIMEOUT) -> subprocess.CompletedProcess:
    r = subprocess.run([*argv(command), *extra], cwd=cwd, capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, f"{command} {' '.join(extra)}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r


def check_run(path: Path, agent: str, stages: tuple | None = None) -> dict:
    """A finished trainer run in ``path``: its files and every stage of ``agent`` (or ``stages``) at the
    smoke frames."""
    summary = json.loads((path / "summary.json").read_text())
    stages = stages or AGENT_STAGES[agent]
    assert set(summary) == set(stages)
    for stage in stages:
        expect = SMOKE["pretrain_frames"] if stage == "pretrain" else SMOKE["finetune_frames"]
        assert summary[stage]["frames"] == expect
        assert (path / "checkpoints" / f"{stage}_final.pt").exists()
        assert (path / "logs" / stage / "scalars" / "eval" / "return.csv").exists()
    assert (path / "config.yaml").exists() and (path / "provenance.json").exists()
    return summary


def printed_summary(stdout: str) -> dict:
    """The trainer's summary, printed as indented JSON at the end of its output."""
    start = re.search(r"^\{$", stdout, re.M)
    assert start, stdout[-2000:]
    return json.JSONDecoder().raw_decode(stdout[start.start():])[0]


# -- quick start: set-up and tests ----------------------------------------------------------------
def test_setup_script_returns_at_once_when_set_up():
    """``bash scripts/setup.sh`` (CI runs it before the tests) is idempotent: on a set-up machine it
    returns 0 at once. When ``pyproject.toml`` is newer than its install stamp it would reinstall
    the package into the virtualenv under the running tests: then it is left to the user."""
    (command,) = SETUP
    stamp = REPO / ".venv" / ".iscm-installed"
    if not stamp.exists() or stamp.stat().st_mtime <= (REPO / "pyproject.toml").stat().st_mtime:
        pytest.skip("pyproject.toml is newer than .venv/.iscm-installed: setup.sh would reinstall; run it first")
    start = time.monotonic()
    r = run(command, REPO, timeout=120)
    assert time.monotonic() - start < 60
    assert "ready: .venv/bin/python" in r.stderr


def test_pytest_command_collects_the_tests():
    """``.venv/bin/python -m pytest -q`` from the repo root, with ``--collect-only`` (this is that
    run; running it again inside itself would take the whole suite twice); the README says how many
    tests it collects."""
    (command,) = PYTEST
    r = run(command, REPO, "--collect-only", "-p", "no:cacheprovider")
    collected = re.search(r"^(\d+) tests collected", r.stdout, re.M)
    assert collected, r.stdout[-2000:]
    assert "tests/commands/test_readme_train.py::test_pytest_command_collects_the_tests" in r.stdout
    said = re.search(r"(\d+) tests, every agent's smoke run", README)
    assert said and said.group(1) == collected.group(1), "the README's test count is not the suite's"


def test_pip_install_names_the_submitit_launcher(tmp_path):
    """``pip install hydra-submitit-launcher`` names the package of the slurm extra, and it is the
    one that provides ``hydra/launcher=submitit_*`` (run offline: it is installed, nothing changes)."""
    (command,) = PIP
    package = command.split()[-1]
    assert f'slurm = ["{package}' in (REPO / "pyproject.toml").read_text()
    r = run(command, tmp_path, "--no-index", "--dry-run")
    assert "already satisfied" in r.stdout
    run(".venv/bin/python -c 'import hydra_plugins.hydra_submitit_launcher'", tmp_path)


# -- the trainer: one run -------------------------------------------------------------------------
_TRAINED: dict[str, Path] = {}  # composed config -> the scratch root of the run it made


@pytest.mark.parametrize("command", TRAIN)
def test_train_command(command, tmp_path):
    """The quick start's main job, the first look and the Training section's command, at the smoke
    preset, from a scratch repo root: the README's run directory with every stage finished."""
    # the README preset's fine-tunings kept at the smoke scale (the main job's cpu preset: pr alone)
    preset = value(command, "preset") if "preset=" in command else "cpu"  # config.yaml's default
    inits = composed_preset(preset)["finetune_inits"]
    command = edit(command, preset="smoke", **{"preset.finetune_inits": f"[{','.join(inits)}]"}, **SMALL)
    stages = ("pretrain", *(f"finetune_{init}" for init in ("full", "pr") if init in inits))
    composed = run(command, tmp_path, "--cfg=job", "--resolve").stdout
    config = yaml.safe_load(composed)
    assert config["preset"]["name"] == "smoke" and config["threads"] == 1
    root = _TRAINED.get(composed)
    if root is None:  # not trained yet in this module: run it
        r = run(command, tmp_path)
        assert printed_summary(r.stdout).keys() == set(stages)
        root = _TRAINED[composed] = tmp_path
    path = root / config["run_dir"]
    assert config["run_dir"] == f"runs/{config['task']['name']}/{config['agent']['name']}/seed{config['seed']}"
    if "task=push_out_three" in command and config["agent"]["name"] == "iscm":  # the quick start's promise
        assert "`runs/push_out_three/iscm/seed0/`" in README and path == root / "runs/push_out_three/iscm/seed0"
    check_run(path, config["agent"]["name"], stages)
    assert yaml.safe_load((path / "config.yaml").read_text())["preset"]["name"] == "smoke"


# -- sweeps ---------------------------------------------------------------------------------------
def test_multirun_sweep_command(tmp_path):
    """``-m agent=iscm,icm seed=0,1,2`` with one seed: hydra's basic launcher, one run after another,
    each in its own run_dir, each a whole smoke run; the sweep dir (``runs/multirun``) in the scratch root."""
    (command,) = SWEEP
    assert value(command, "agent") == "iscm,icm"
    command = edit(command, seed="0", preset="smoke", **SMALL)
    r = run(command, tmp_path)
    assert r.stdout.count('"finetune_pr": {') == 2  # each run prints its summary
    for agent in ("iscm", "icm"):  # their smoke runs: test_train.py's smoke test leaves them to this one
        check_smoke_run(tmp_path / "runs/push_out_three" / agent / "seed0", agent)
    assert (tmp_path / "runs/multirun").is_dir()


def test_slurm_command_composes_for_slurm(tmp_path):
    """The Slurm sweep's launcher settings compose with hydra's submitit plugin (``--cfg=hydra`` on
    its first job: hydra prints the config and submits nothing; there is no cluster here)."""
    (command,) = SLURM
    assert value(command, "hydra/launcher") == "slurm" and value(command, "preset") == "paper"
    first = {key: value(command, key).split(",")[0] for key in ("agent", "seed")}
    args = shlex.split(edit(command, **first, **{"hydra.launcher.partition": "debug"}))
    assert args[3] == "-m"
    del args[3]  # hydra's --cfg prints one job's config, not a multirun's
    r = run(shlex.join(args), tmp_path, "--cfg=hydra")
    launcher = yaml.safe_load(r.stdout)["hydra"]["launcher"]
    assert launcher["_target_"].endswith("submitit_launcher.SlurmLauncher")
    assert launcher["partition"] == "debug" and launcher["gpus_per_node"] == 1 and launcher["nodes"] == 1
    assert launcher["submitit_folder"].startswith("${hydra.sweep.dir}/")


def test_slurm_sweep_runs_through_submitit_locally(tmp_path):
    """The README's local check of the Slurm path: the same kind of sweep (its launcher slurm_local,
    submitit's local executor), each run a job process with its submitit logs in the sweep dir."""
    (command,) = SLURM_LOCAL
    (slurm,) = SLURM
    # The same sweep as the Slurm command but for the launcher, preset, partition and the sweep's values.
    differ = ("hydra/launcher", "preset", "hydra.launcher.partition", "agent", "seed")
    keep = [a for a in shlex.split(slurm) if a.split("=", 1)[0] not in differ]
    assert keep == [a for a in shlex.split(command) if a.split("=", 1)[0] not in differ]
    r = run(edit(command, **SMALL), tmp_path)
    agent, seeds = value(command, "agent"), value(command, "seed").split(",")
    assert agent == "ddpg" and len(seeds) == 2
    assert "Submitit 'local' sweep output dir : runs/multirun" in r.stdout
    for seed in seeds:  # DDPG's smoke runs: test_train.py's smoke test leaves them to this one
        check_smoke_run(tmp_path / "runs/push_out_three" / agent / f"seed{seed}", agent)
    jobs = [p for p in (tmp_path / "runs/multirun/.submitit").iterdir() if p.name.isdigit()]  # one a job id
    assert len(jobs) == len(seeds)
    for job in jobs:  # each job ran the trainer in its own process and printed its summary to its log
        assert (job / f"{job.name}_0_result.pkl").exists()
        assert printed_summary((job / f"{job.name}_0_log.out").read_text()).keys() == {"finetune_scratch"}


# -- the study, its report and a video --------------------------------------------------------------
STUDY_AGENTS = ["ddpg", "iscm"]  # a baseline and the agent the README's record and probe commands show


def small_study(command: str) -> str:
    return edit(command, preset="smoke", seeds="1", agents=f"[{','.join(STUDY_AGENTS)}]", progress="false")


@pytest.fixture(scope="module")
def study_root(tmp_path_factory):
    """The README's study command at the smoke preset, one seed, two agents (side by side, jobs=2 as
    the README's), from a scratch repo root; its report and record tests read what it made."""
    (command,) = STUDY
    root = tmp_path_factory.mktemp("study")
    r = run(small_study(command), root)
    return root, r


def test_study_command(study_root):
    root, r = study_root
    assert "hydra/launcher=joblib hydra.launcher.n_jobs=2" in r.stdout  # two runs at a time, as the README says
    for agent in STUDY_AGENTS:
        assert f"{agent:>9} seed 0: new" in r.stdout
        check_run(root / "runs/study/smoke" / agent / "seed0", agent)
        exported = root / "results/smoke" / agent / "seed0"  # the small files, copied to results/
        assert {p.name for p in exported.iterdir()} >= {"config.yaml", "summary.json", "provenance.json", "logs"}
        assert not (exported / "checkpoints").exists()
    again = run(small_study(STUDY[0]), root)  # the same command again: everything is done, nothing runs
    assert all(f"{agent:>9} seed 0: done" in again.stdout for agent in STUDY_AGENTS)


def test_report_command(study_root):
    """``report preset=<the study's>`` at the smoke preset: the README's outputs, docs/results.md and
    docs/figures/, in the scratch root, from the study's results/."""
    root, _ = study_root
    (command,) = [c for c in REPORT if "page=" not in c]
    assert "docs/results.md and docs/figures/" in TEXT[TEXT.index(command):].splitlines()[0]
    r = run(edit(command, preset="smoke"), root)
    assert "wrote docs/results.md" in r.stdout
    text = (root / "docs/results.md").read_text()
    assert "python -m iscm_torchrl.report preset=smoke" in text and "ISCM" in text
    figures = sorted(p.name for p in (root / "docs/figures").glob("*.png"))
    assert figures and all(f"figures/{name}" in text for name in figures)


def test_round3_report_command_rebuilds_the_committed_round3_page(tmp_path):
    """``report preset=round3 page=docs/round3`` from the committed results/round3/: the same bytes as the
    committed docs/round3/results.md and its figures (a results/round3 commit without its rebuilt page
    fails here); written to a scratch folder (results=, figures_dir=), the page's links as in docs/round3."""
    (command,) = [c for c in REPORT if "page=" in c]
    page = REPO / value(command, "page")
    out = tmp_path / "round3"
    run(edit(command, results=str(out / "results.md"), figures_dir=str(out / "figures")), REPO)
    assert (out / "results.md").read_text() == (page / "results.md").read_text()
    assert "# Results: the paper's study at the `round3` preset" in (page / "results.md").read_text()
    made = sorted(p.name for p in (out / "figures").iterdir())
    assert made and made == sorted(p.name for p in (page / "figures").iterdir())
    for name in made:  # matplotlib names itself in a PNG: compare where it drew the committed ones
        committed = (page / "figures" / name).read_bytes()
        if f"Matplotlib version{matplotlib.__version__}".encode() in committed:
            assert (out / "figures" / name).read_bytes() == committed, name


def test_record_command(study_root):
    """``record run=runs/study/<preset>/iscm/seed0 stage=finetune_pr`` on the smoke study's run: its
    default output ``<run>/episode.mp4``, frames and an AAC sound track at 20 frames/s."""
    import imageio_ffmpeg
    import numpy as np

    root, _ = study_root
    (command,) = RECORD
    # The README's run: the study's layout <root>/<preset>/<agent>/seed<seed>, at its command's preset.
    layout = re.fullmatch(r"runs/study/(\w+)/(\w+)/seed(\d+)", value(command, "run"))
    assert layout and layout.group(1) == value(STUDY[0], "preset") and layout.group(2) in STUDY_AGENTS
    run_path = f"runs/study/smoke/{layout.group(2)}/seed{layout.group(3)}"
    r = run(edit(command, run=run_path, size="112"), root)
    out = root / run_path / "episode.mp4"
    frames = imageio_ffmpeg.read_frames(str(out))
    meta = next(frames)
    assert meta["audio_codec"] == "aac" and meta["size"] == (3 * 112, 112) and meta["fps"] == 20
    images = [np.frombuffer(f, dtype=np.uint8) for f in frames]
    assert 1 <= len(images) <= 50 and images[0].std() > 10
    assert int(r.stdout.split(" frames")[0].rsplit(" ", 1)[-1]) == len(images)  # "... <steps> frames ..."


def test_probe_command(study_root):
    """``probe run=runs/study/<preset>/iscm/seed0`` on the smoke study's run: a table with a row for each
    behaviour, the scripted pushes heard, each reward the sum of its terms."""
    root, _ = study_root
    (command,) = PROBE
    layout = re.fullmatch(r"runs/study/(\w+)/(\w+)/seed(\d+)", value(command, "run"))
    assert layout and layout.group(1) == value(STUDY[0], "preset") and layout.group(2) in STUDY_AGENTS
    r = run(edit(command, run=f"runs/study/smoke/{layout.group(2)}/seed{layout.group(3)}", episodes="1"), root)
    rows = {line.split(" | ")[0].strip("| "): line.strip("|").split(" | ") for line in r.stdout.splitlines()
            if line.startswith("| ") and not line.startswith("| behaviour")}
    assert set(rows) == {"policy", "random", "scripted"}
    for cells in rows.values():
        transitions, sound = int(cells[1]), int(cells[2])
        assert 1 <= transitions <= 49 and 0 <= sound <= transitions
        dynamics, crossmodal, reward = float(cells[3]), float(cells[7]), float(cells[8])
        assert abs(dynamics + crossmodal - reward) <= 0.002  # the printed terms add up (3 decimals)
        saturation, tanh_grad = float(cells[10]), float(cells[11])
        # a component within 0.05 of a bound has tanh' = 1 - a^2 < 0.0975, any other at most 1
        assert 0 <= tanh_grad <= 1 - 0.9025 * saturation + 0.01  # (saturation printed to 2 decimals)
    assert int(rows["scripted"][2]) > 0  # the scripted pushes hit the cubes
