"""The report: statistics by hand, and figures and tables from synthetic run directories."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from iscm_torchrl.study import AGENT_STAGES
from iscm_torchrl.study.claims import claims, compare, verdict, verdict_changed
from iscm_torchrl.study.report import make_report
from iscm_torchrl.study.runs import Study, auc, binned, mean_ci
from iscm_torchrl.study.tables import diagnostic_rows

REPO = Path(__file__).resolve().parents[2]


def test_mean_ci_is_the_student_t_interval():
    m, h = mean_ci([1.0, 2.0, 3.0])
    assert m == 2.0 and h == pytest.approx(4.302653 * 1.0 / math.sqrt(3), rel=1e-5)  # t(0.975, 2) * s / sqrt(n)
    m, h = mean_ci([5.0])
    assert m == 5.0 and math.isnan(h)


def test_binned_means_and_auc():
    curve = np.array([[10, 1.0], [40, 3.0], [60, 5.0], [100, 7.0]])  # frames, value
    assert binned(curve, total=100, bins=2).tolist() == [2.0, 6.0]
    assert np.isnan(binned(curve[:2], total=100, bins=2)[1])
    flat = np.array([[50, -1.0]])
    assert auc(flat, 100) == -1.0
    # Flat at 0 to frame 50, then a ramp to 1 at frame 100: area 25 over 100 frames.
    assert auc(np.array([[50, 0.0], [100, 1.0]]), 100) == pytest.approx(0.25)
    # The episodes of one batch share a frame count: they are averaged, not dropped.
    batches = np.array([[50, 0.0], [50, 10.0], [50, 10.0], [50, 0.0], [100, 0.0], [100, 10.0], [100, 10.0], [100, 0.0]])
    assert auc(batches, 100) == pytest.approx(5.0)


def test_welch_difference_and_verdicts():
    diff, half = compare([1.0, 1.1, 0.9], [0.0, 0.1, -0.1])
    # By hand: each side's variance 0.01 (ddof 1) over 3 seeds, se = sqrt(2 * 0.01 / 3) = 0.0816497;
    # Welch's dof = (2 v)^2 / (2 v^2 / 2) = 4 with v = 0.01 / 3; t(0.975, 4) = 2.7764451 (the t table).
    assert diff == pytest.approx(1.0) and half == pytest.approx(2.7764451 * 0.0816497, rel=1e-6)
    assert verdict(diff, half, "positive").startswith("holds")
    assert verdict(-diff, half, "positive").startswith("does not hold")
    assert verdict(0.1, 0.5, "positive").startswith("not shown")
    assert verdict(0.1, 0.5, "zero").startswith("consistent")
    assert verdict(diff, half, "zero").startswith("does not hold")
    assert "no interval" in verdict(*compare([1.0], [0.0]), "positive")
    assert verdict(*compare([-1.0], [-1.0]), "positive").endswith("the difference is zero")
    assert verdict(*compare([-1.0, -1.0], [-1.0, -1.0]), "positive").endswith("points nowhere: it is zero")
    assert verdict(-0.1, 0.5, "positive").endswith("points the other way")
    # Round 1 against round 2: by the verdict's kind, not its wording after it.
    assert verdict_changed("holds (the interval is above 0)", "holds (the interval is above 0)") == "no"
    assert verdict_changed("not shown (the interval contains 0); the mean difference points the other way",
                           "not shown (the interval contains 0); the mean difference points the claimed way") == "no"
    assert verdict_changed("does not hold (the interval is below 0: the opposite)",
                           "not shown (the interval contains 0)") == "yes"
    assert verdict_changed("not shown (the interval contains 0)", "holds (the interval is above 0)") == "yes"
    assert verdict_changed(verdict(*compare([1.0], [0.0]), "positive"), "holds").startswith("not yet")
    assert verdict_changed("holds", None) == "not checked in round 1"
    # A statistic a run did not log (NaN) is left out, not taken for a missing seed.
    diff, half = compare([1.0, 1.1, float("nan")], [0.0, 0.1])
    assert diff == pytest.approx(1.0) and not math.isnan(half)


def _fake_run(root: Path, agent: str, seed: int, level: float) -> None:
    """A finished run whose returns sit at ``level`` (+ a little per seed)."""
    path = root / "cpu" / agent / f"seed{seed}"
    summary = {}
    for stage in AGENT_STAGES[agent]:
        total = 200 if stage == "pretrain" else 100
        value = level + 0.01 * seed + (0.3 if stage == "finetune_full" else 0.0)
        scalars = path / "logs" / stage / "scalars"
        for name, v in (("train/episode_reward", value), ("eval/return", value - 0.5), ("train/success", 0.5),
                        ("explore/impacts", 10 * level + seed), ("explore/cube_displacement", 0.1),
                        ("explore/sound_fraction", 0.2)):
            if name.startswith("explore") and stage != "pretrain":
                continue
            (scalars / name).parent.mkdir(parents=True, exist_ok=True)
            (scalars / f"{name}.csv").write_text("".join(f"{f},{v}\n" for f in range(10, total + 1, 10)))
        summary[stage] = {"frames": total, "final_return": value, "final_success": 0.5}
    (path / "summary.json").write_text(json.dumps(summary))
    (path / "config.yaml").write_text("preset: {pretrain_frames: 200, finetune_frames: 100, encoder: lite, "
                                      "batch_size: 8}\n")
    (path / "provenance.json").write_text(json.dumps([{"commit": "abc123", "machine": "test box"}]))


@pytest.fixture
def few_resamples(monkeypatch):
    """200 bootstrap resamples in place of the report's 2,000: the tests of a report's layout and
    numbers below check what a resample count does not change (the committed pages' rebuild keeps
    2,000), and the resamples are most of a report's time."""
    from iscm_torchrl.study import rl_stats

    monkeypatch.setattr(rl_stats, "REPS", 200)


def test_report_from_synthetic_runs(tmp_path, few_resamples):
    root = tmp_path / "runs"
    for seed in range(3):
        for agent, level in (("ddpg", -1.0), ("ddpg_enc", -0.9), ("icm", -0.5), ("iscm", 0.0), ("iscm_reg", 0.0)):
            _fake_run(root, agent, seed, level)
    out = tmp_path / "docs"
    results = make_report(root, "cpu", out / "figures", out / "results.md", bins=4, command="report")
    text = results.read_text()
    for name in ("fig2_pretrain_extrinsic", "fig3_finetune", "fig4_discriminator_vs_regressor", "fig5_exploration",
                 "fig6_aggregate"):
        assert (out / "figures" / f"{name}.png").stat().st_size > 5000
        assert f"](figures/{name}.png)" in text
    assert "`abc123`" in text and "test box" in text
    # ISCM-PR's training episodes sit at 0.0 + 0.01 * seed (mean 0.01 over seeds 0, 1, 2), its
    # evaluations 0.5 lower: each column must read its own curve.
    row = [c.strip() for c in next(ln for ln in text.splitlines() if ln.startswith("| ISCM-PR |")).split("|")]
    assert row[2] == "3" and row[3].startswith("0.01 ±")  # final return (summary)
    assert row[5].startswith("-0.49 ±") and row[6].startswith("0.01 ±")  # AUC eval, AUC train
    # the exploration statistics' IQM: ICM's impacts are -5, -4, -3 over the seeds (the IQM of three
    # values is their mean), its displacement 0.1 and sound 0.2 on every seed
    lines = text.splitlines()
    table = lines[next(i for i, ln in enumerate(lines) if ln.startswith("| agent | seeds | IQM impacts")):]
    row = [c.strip() for c in next(ln for ln in table if ln.startswith("| ICM |")).split("|")]
    assert row[2] == "3" and row[3].startswith("-4.00 [") and row[4].startswith("0.100") and row[5].startswith("0.200")
    low, high = (float(x) for x in row[3].split("[")[1].rstrip("]").split(","))
    assert -5.0 <= low < -4.0 < high <= -3.0
    verdicts = {c: v for c, _, _, v in claims(*_rows(root))}
    assert verdicts["Fig. 3: ISCM above ICM"].startswith("holds")
    assert verdicts["Fig. 4: discriminator and regressor comparable (ISCM vs ISCM/Reg)"].startswith("consistent")
    assert verdicts["Sec. IV: with sound the agent interacts more with the objects"].startswith("holds")


def test_round3_page_has_the_control_the_random_anchor_and_round2_beside(tmp_path, few_resamples):
    """Round 3's page (preset=round3): the control ICM-Random-PR as a variant, its pre-training as the
    uniform-random-actions row and anchor of the claims about interaction, and round 2's verdicts
    (docs/results.md's own claims table, not the round-1 tables it quotes) and tables beside."""
    from iscm_torchrl.study.claims import previous_verdicts

    root = tmp_path / "runs"
    for seed in range(3):
        for agent, level in (("ddpg", -1.0), ("icm", -0.5), ("iscm", 0.0), ("icm_random", -0.8)):
            _fake_run(root, agent, seed, level)
    (root / "cpu").rename(root / "round3")
    out = tmp_path / "docs"
    text = make_report(root, "round3", out / "figures", out / "results.md", bins=4, command="report",
                       page="docs/round3").read_text()
    lines = text.splitlines()
    for name in ("fig2_pretrain_extrinsic", "fig3_finetune", "fig5_exploration"):  # each with the control's curve
        assert f"](figures/{name}.png)" in text
    assert "Variant runs finished: 18 of 27" in text and "ICM-Random-PR 3)." in text  # 8 variants + the control
    row = [c.strip() for c in next(ln for ln in lines if ln.startswith("| uniform random actions |")).split("|")]
    assert row[2] == "3" and row[6].startswith("-7.00 ±")  # impacts: 10 * level + seed, seeds 0-2
    claims_rows = {ln.split(" | ")[0][2:]: ln.split(" | ") for ln in lines if ln.startswith(("| Sec.", "| Control:"))}
    impacts = claims_rows["Sec. IV: ICM interacts more with the objects than uniform random actions "
                          "(impacts per episode)"]
    assert impacts[1].startswith("impacts per episode, ICM - random: +3.000") and impacts[3].startswith("holds")
    fig2 = next(ln for ln in lines if ln.startswith("| Fig. 2: ISCM collects more extrinsic reward during pre-training "
                                                     "than uniform random actions |")).split(" | ")
    assert fig2[1].startswith("mean pre-training episode return, ISCM - random: +0.800") and fig2[3].startswith("holds")
    control = claims_rows["Control: curiosity's data makes a better encoder than random data "
                          "(ICM-PR above ICM-Random-PR)"]
    assert control[3].startswith("holds")  # ICM-PR's returns sit 0.3 above the control's
    assert "| claim | numbers (Welch) | P(improvement) | verdict | round 2 verdict | changed |" in text
    round2 = previous_verdicts(REPO / "docs" / "results.md")
    fig3 = next(ln for ln in lines if ln.startswith("| Fig. 3: ISCM above ICM |")).split(" | ")
    assert fig3[4] == round2["Fig. 3: ISCM above ICM"] != previous_verdicts(REPO / "docs" / "round1" / "results.md")[
        "Fig. 3: ISCM above ICM"]
    assert "## Round 2 (before the arm went where the action says)" in text
    assert "[docs/results.md](../results.md)" in text
    assert "### Fine-tuning" in text.split("## Round 2")[1]
    # the diagnostics: the control's curiosity model and actor, not a property of random actions
    assert "| ICM on uniform random actions (the control) | 3 |" in text.split("## Diagnostics")[1]


def _rows(root):
    from iscm_torchrl.study.runs import Study
    from iscm_torchrl.study.tables import exploration_rows, variant_rows

    study = Study.load(root, "cpu")
    return variant_rows(study), exploration_rows(study)


def test_the_number_of_seeds_is_the_widest_sweep_that_started_a_run(tmp_path):
    """A run first started alone (``seed=0``) and then by the study's sweep: the study has 5 seeds,
    whichever run is read first."""
    root = tmp_path / "runs"
    for agent in ("icm", "iscm"):
        _fake_run(root, agent, 0, 0.0)
    starts = [{"commit": "a", "machine": "m", "argv": ["train.py", "-m", "seed=0", "agent=icm"]},
              {"commit": "b", "machine": "m", "argv": ["train.py", "-m", "seed=0,1,2,3,4", "agent=icm"]}]
    (root / "cpu" / "icm" / "seed0" / "provenance.json").write_text(json.dumps(starts))
    assert Study.load(root, "cpu").seeds() == 5
    (root / "cpu" / "icm" / "seed0" / "provenance.json").write_text(json.dumps(starts[:1]))
    assert Study.load(root, "cpu").seeds() == 1


def test_a_figure_with_nothing_to_draw_is_not_left_from_an_earlier_build(tmp_path, few_resamples):
    root, out = tmp_path / "runs", tmp_path / "docs"
    for seed in range(2):
        _fake_run(root, "icm", seed, 0.0)
    make_report(root, "cpu", out / "figures", out / "results.md", bins=4, command="report")
    assert (out / "figures" / "fig3_finetune.png").exists()
    for seed in range(2):  # the fine-tunings taken out (to be run again), the pre-trainings kept
        summary = root / "cpu" / "icm" / f"seed{seed}" / "summary.json"
        summary.write_text(json.dumps({"pretrain": json.loads(summary.read_text())["pretrain"]}))
    text = make_report(root, "cpu", out / "figures", out / "results.md", bins=4, command="report").read_text()
    assert not (out / "figures" / "fig3_finetune.png").exists() and "fig3_finetune" not in text
    assert (out / "figures" / "fig2_pretrain_extrinsic.png").exists() and "fig2_pretrain_extrinsic" in text


def test_the_fine_tuning_diagnostics_read_each_runs_q_and_saturation(tmp_path):
    """Q at the start and 1,000 frames later from the summary, at the end from the last logged Q;
    saturation over the first 1,000 frames of updates and over the stage."""
    root = tmp_path / "runs"
    for seed in range(2):
        _fake_run(root, "ddpg", seed, -1.0)
        run = root / "cpu" / "ddpg" / f"seed{seed}"
        summary = json.loads((run / "summary.json").read_text())
        summary["finetune_scratch"]["q_value"] = {"start": -0.1 * seed, "start_frames": 100, "after_1000": -0.5}
        (run / "summary.json").write_text(json.dumps(summary))
        scalars = run / "logs" / "finetune_scratch" / "scalars" / "train"
        (scalars / "q_value.csv").write_text("".join(f"{f},{f / 1000 + seed}\n" for f in range(100, 2001, 100)))
        (scalars / "action_saturation.csv").write_text(  # 1.0 to frame 1,000, then 0.0 (10 logs of 20)
            "".join(f"{f},{1.0 if f <= 1000 else 0.0}\n" for f in range(100, 2001, 100)))
    _, fine = diagnostic_rows(Study.load(root, "cpu"))
    row = next(r for r in fine if r[0] == "DDPG")
    assert row[1] == "2" and row[2].startswith("-0.050 ±") and row[3] == "-0.500 ± 0.000"
    assert row[4].startswith("2.500 ±")  # the last Q logged: 2.0 and 3.0
    # logs at 100, ..., 1,000 (1.0) and 1,100 (0.0) lie in the first 1,000 frames from 100: 10 of 11
    assert row[5] == f"{10 / 11:.3f} ± 0.000" and row[6] == "0.500 ± 0.000"


def test_report_without_runs_is_a_one_line_error(tmp_path):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "iscm_torchrl.report", f"root={tmp_path}"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2 and "no finished runs" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_a_page_of_another_preset_is_not_overwritten(tmp_path):
    """``report preset=round3`` where ``results`` holds round 2's page (the default page=docs): refused in
    one line, exit code 2, the page as it was and no figure written."""
    page = tmp_path / "docs" / "results.md"
    page.parent.mkdir()
    page.write_text("# Results: the paper's study at the `study` preset\n\nround 2\n")
    r = subprocess.run([sys.executable, "-m", "iscm_torchrl.report", "preset=round3", f"page={tmp_path / 'docs'}"],
                       cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "holds the page of preset=study" in r.stderr and "page=docs/round3" in r.stderr
    assert page.read_text().endswith("round 2\n") and not (tmp_path / "docs" / "figures").exists()


def test_bands_are_bootstrap_intervals_inside_the_seeds_range(tmp_path):
    """A percentile-bootstrap band of a mean over seeds lies between the seeds' lowest and highest values."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from iscm_torchrl.study.figures import _band
    from iscm_torchrl.study.runs import Study

    _fake_run(tmp_path, "ddpg", 0, -1.0)
    _fake_run(tmp_path, "ddpg", 1, 0.5)
    study = Study.load(tmp_path, "cpu")
    fig, ax = plt.subplots()
    _band(ax, study, study.runs["ddpg"], "finetune_scratch", "train/episode_reward", 100, 2, "DDPG", "k", False)
    y = np.concatenate([path.vertices[:, 1] for c in ax.collections for path in c.get_paths()])
    plt.close(fig)
    assert y.size and y.min() >= -1.0 and y.max() <= 0.51 + 1e-9


def test_iqm_and_probability_of_improvement_by_hand():
    from scipy import stats

    from iscm_torchrl.study.rl_stats import iqm_interval, probability_of_improvement

    values = [0.1, -0.3, 0.7, 0.2, 0.5]
    point, low, high = iqm_interval(values)
    assert point == pytest.approx(stats.trim_mean(values, 0.25)) == pytest.approx((0.1 + 0.2 + 0.5) / 3)
    assert low < point < high and low >= min(values) and high <= max(values)
    a, b = [1.0, 2.0, 3.0], [2.0, 0.0, 0.5]
    # P(a > b) over the 9 pairs, ties half: a=1 beats 0, 0.5 and ties nothing; 2 beats 0, 0.5, ties 2; 3 beats all
    point, low, high = probability_of_improvement(a, b)
    assert point == pytest.approx((2 + 2.5 + 3) / 9)
    assert 0 <= low <= point <= high <= 1
    assert probability_of_improvement(b, a)[0] == pytest.approx(1 - (2 + 2.5 + 3) / 9)


def test_the_report_is_the_same_bytes_twice(tmp_path, few_resamples):
    root = tmp_path / "runs"
    for seed in range(2):
        for agent, level in (("ddpg", -1.0), ("iscm", 0.0)):
            _fake_run(root, agent, seed, level)
    outs = []
    for k in range(2):
        out = tmp_path / f"docs{k}"
        make_report(root, "cpu", out / "figures", out / "results.md", bins=4, command="report")
        outs.append(out)
    files = sorted(p.relative_to(outs[0]) for p in outs[0].rglob("*") if p.is_file())
    assert files and all((outs[0] / f).read_bytes() == (outs[1] / f).read_bytes() for f in files)


def test_the_committed_page_and_figures_are_the_rebuild_of_the_committed_runs(tmp_path):
    """docs/results.md and docs/figures/ are what the README's report command makes from results/
    (a results/ commit without its rebuilt page fails here)."""
    docs = tmp_path / "docs"
    r = subprocess.run([sys.executable, "-m", "iscm_torchrl.report", "preset=study", f"results={docs / 'results.md'}",
                        f"figures_dir={docs / 'figures'}"], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert (docs / "results.md").read_text() == (REPO / "docs" / "results.md").read_text()
    made = sorted(p.name for p in (docs / "figures").iterdir())
    assert made and made == sorted(p.name for p in (REPO / "docs" / "figures").iterdir())
    import matplotlib

    for name in made:
        committed = (REPO / "docs" / "figures" / name).read_bytes()
        # a PNG's bytes are matplotlib's own (it names itself in the file): compare them where the
        # version is the one that drew the committed figures, else only that the figure is drawn
        if f"Matplotlib version{matplotlib.__version__}".encode() in committed:
            assert (docs / "figures" / name).read_bytes() == committed, name


def test_previous_round_quotes_its_tables_not_notes_named_like_them(tmp_path):
    """The previous round's page gives its three tables' sections, matched by their whole heading: a
    notes section whose name only begins like one ("Pre-training that explores") stays on its page."""
    from iscm_torchrl.study.report import FINETUNE_HEADING, PRETRAIN_HEADING, Round, previous_sections

    page = tmp_path / "results.md"
    page.write_text(f"# Results\n\n## {FINETUNE_HEADING}\n\nfine table\n\n## {PRETRAIN_HEADING}\n\nexplore table\n\n"
                    "## Pre-training that explores\n\nnotes text\n\n## Fine-tuning at length\n\nmore notes\n")
    text = "\n".join(previous_sections(Round("round 9", "before", str(page), "about")))
    assert f"### {FINETUNE_HEADING}" in text and "fine table" in text and "explore table" in text
    assert "notes text" not in text and "more notes" not in text


def test_round4_page_stands_beside_round3(tmp_path, few_resamples):
    """The round-4 preset's page (docs/round4, ready for its study) quotes round 3's tables as they
    are on docs/round3/results.md, its link from docs/round4, and round 3's verdicts beside its own."""
    root = tmp_path / "runs"
    for seed in range(2):
        for agent, level in (("ddpg", -1.0), ("iscm", 0.0)):
            _fake_run(root, agent, seed, level)
    (root / "cpu").rename(root / "round4")
    out = tmp_path / "docs"
    text = make_report(root, "round4", out / "figures", out / "results.md", bins=4, command="report",
                       page="docs/round4").read_text()
    mine, quoted = text.split("## Round 3 (before the task was calibrated)")
    assert "[docs/round3/results.md](../round3/results.md)" in quoted
    assert "### Fine-tuning" in quoted and "| ICM-Random-PR | 5 | -1.00 ± 0.00 |" in quoted  # round 3's row
    assert "| claim | numbers (Welch) | P(improvement) | verdict | round 3 verdict | changed |" in mine
