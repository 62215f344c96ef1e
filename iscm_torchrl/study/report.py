"""The study's results page and figures, from its runs' committed small files.

``python -m iscm_torchrl.report preset=study`` reads ``<root>/<preset>/<agent>/seed<seed>/``
(default root ``results/``, where the study copies each run's config, summary, provenance and CSV
logs as each stage finishes; a run directory of :mod:`iscm_torchrl.study` has the same layout) and
writes, the same bytes from the same inputs:

- ``fig2_pretrain_extrinsic.png``: extrinsic episode return monitored (never used) during
  pre-training, ICM vs ISCM (the paper's Fig. 2), and uniform random actions where the study has the control;
- ``fig3_finetune.png``: fine-tuning episode return of DDPG, ICM, ICM-PR, ISCM, ISCM-PR (Fig. 3), and the
  control ICM-Random-PR where the study ran it;
- ``fig4_discriminator_vs_regressor.png``: ISCM and ISCM-PR against ISCM/Reg and ISCM/Reg-PR (Fig. 4);
- ``fig5_exploration.png``: impacts per episode, cube displacement and fraction of steps with
  sound during pre-training, per curiosity agent (and uniform random actions: the control's pre-training);
- ``fig6_aggregate.png``: the interquartile mean (IQM) of each variant's fine-tuning AUC and final
  return, with 95% stratified-bootstrap intervals (rliable);
- ``results.md``: the tables (mean and 95% Student-t interval over seeds; IQM and bootstrap
  intervals), the paper's claims checked by a Welch interval and by the probability of
  improvement, beside the previous round's verdicts (the round ``docs/rounds.yaml`` puts the preset's
  page beside), the fidelity diagnostics, the commands, the commits and the machines.

Curves: each seed's episodes are averaged in ``bins`` equal frame windows, then the seeds are
averaged; the band is the 95% percentile-bootstrap interval of that mean over seeds (no band with
one seed). Only finished stages (in ``summary.json``) are used.

The page is put together here from :mod:`~iscm_torchrl.study.runs` (the runs and per-run numbers),
:mod:`~iscm_torchrl.study.tables` (rows and tables), :mod:`~iscm_torchrl.study.claims` (the claim
checks and the previous round's verdicts) and :mod:`~iscm_torchrl.study.figures` (the figures).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from omegaconf import DictConfig

from iscm_torchrl.study.claims import CLAIMS_HEADING, claims, page_sections, previous_verdicts, verdict_changed
from iscm_torchrl.study.figures import figure_aggregate, figure_curves, figure_pretrain
from iscm_torchrl.study.runs import Study
from iscm_torchrl.study.tables import (
    EXPLORE,
    diagnostic_rows,
    exploration_rows,
    fmt_mean_ci,
    iqm_rows,
    markdown_table,
    variant_rows,
)
from iscm_torchrl.study.variants import AGENT_LABELS, AGENT_STAGES, VARIANTS, study_variants
from iscm_torchrl.trainer.config_check import CONFIG_DIR, ConfigError, check_output_file, check_writable_dir

FINETUNE_HEADING = "Fine-tuning (task `push_out_ceramic`, sound off, encoder frozen)"
PRETRAIN_HEADING = "Pre-training exploration (task `push_out_three`, with sound; extrinsic reward never used)"
# The sections a later round's page quotes from this one, by their whole heading (a notes section whose
# name merely begins the same way is not one of them).
QUOTED = (FINETUNE_HEADING, PRETRAIN_HEADING, CLAIMS_HEADING)
FIG3 = ("DDPG", "DDPG-Enc", "ICM", "ICM-PR", "ISCM", "ISCM-PR", "ICM-Random-PR")
FIG4 = ("ISCM", "ISCM-PR", "ISCM/Reg", "ISCM/Reg-PR")
# The page's figures in its order: file name -> its drawing on (study, path, bins), False where nothing
# finished to draw. A new figure is a line here.
FIGURES: dict[str, Callable[[Study, Path, int], bool]] = {
    "fig2_pretrain_extrinsic.png": lambda study, path, bins: figure_pretrain(
        study, (("train/episode_reward", "extrinsic episode return (monitored)"),), ("icm", "iscm", "icm_random"),
        "Fig. 2: extrinsic reward during pre-training", path, bins),
    "fig3_finetune.png": lambda study, path, bins: figure_curves(study, FIG3, "Fig. 3: fine-tuning", path, bins),
    "fig4_discriminator_vs_regressor.png": lambda study, path, bins: figure_curves(
        study, FIG4, "Fig. 4: discriminator vs regressor", path, bins),
    "fig5_exploration.png": lambda study, path, bins: figure_pretrain(
        study, tuple((f"explore/{n}", label) for n, label in EXPLORE), tuple(AGENT_LABELS),
        "Exploration during pre-training", path, bins),
    "fig6_aggregate.png": lambda study, path, bins: figure_aggregate(variant_rows(study), path),
}
TITLE = "# Results: the paper's study at the `{}` preset"


@dataclass(frozen=True)
class Round:
    """An earlier study round that a page puts beside its own: its ``name``, what was different
    then (``before``), its results ``page`` (from the repository's root) and a paragraph ``about``
    it (``{rel}``: the link to its page from the page being made)."""

    name: str
    before: str
    page: str
    about: str


REPO = Path(__file__).resolve().parents[2]
ROUNDS = REPO / "docs" / "rounds.yaml"  # the earlier rounds and which one each preset's page stands beside


def previous_round(preset: str) -> Round:
    """The earlier round that ``preset``'s page stands beside (:data:`ROUNDS`)."""
    from omegaconf import OmegaConf

    rounds = OmegaConf.load(ROUNDS)
    return Round(**rounds.rounds[rounds.beside.get(preset, rounds.beside.default)])


def previous_sections(previous: Round) -> list[str]:
    """The previous round's tables (its page's fine-tuning, pre-training and claims sections, as they
    are), headings one level down."""
    page = REPO / previous.page
    if not page.exists():
        return [f"({previous.page} is missing)"]
    keep = [sec for sec in page_sections(page) if sec.partition("\n")[0] in QUOTED]
    return [line for sec in keep for line in ("### " + sec.strip()).splitlines() + [""]]


def _agents_override(study: Study) -> str:
    """`` 'agents=[...]'`` where the study's sweep had other agents than the study command's default."""
    from omegaconf import OmegaConf

    default = list(OmegaConf.load(CONFIG_DIR / "study.yaml").agents)
    agents = [a for a in AGENT_STAGES if a in study.agents()]
    return "" if agents == default else f" 'agents=[{','.join(agents)}]'"


def _heading(study: Study, command: str) -> list[str]:
    """The page's title, the commands that made it, the runs' commits and machines, the scale and
    how far the study is."""
    commits, machines = study.provenance()
    cfg_path = next((p / "config.yaml" for runs in study.runs.values() for p in runs.values()), None)
    preset = {}
    if cfg_path is not None:
        from omegaconf import OmegaConf

        preset = OmegaConf.to_container(OmegaConf.load(cfg_path)).get("preset", {})
    lines = [
        TITLE.format(study.preset), "",
        f"Made by `{command}` from the runs' files in `{study.root / study.preset}` (committed: a clone "
        "rebuilds this page and its figures byte for byte), which the study command below made.", "",
        "```", f"python -m iscm_torchrl.study preset={study.preset} seeds={study.seeds()}{_agents_override(study)}",
        command, "```", "",
        "- Runs made by commit(s): " + (", ".join(f"`{c}`" for c in sorted(commits)) or "not recorded"),
        "- Machine(s): " + ("; ".join(sorted(machines)) or "not recorded"),
    ]
    if preset:
        lines.append(f"- Scale: {preset.get('pretrain_frames')} pre-training and {preset.get('finetune_frames')} "
                     f"fine-tuning frames a run, `{preset.get('encoder')}` encoder, batch {preset.get('batch_size')} "
                     "(the paper: 200K and 30K frames, 4 seeds, the 39,200-feature encoder).")
    variants = study_variants(study.agents())
    finished = sum(len(study.finished(*VARIANTS[v])) for v in variants)
    expected = len(variants) * study.seeds()
    status = ("complete" if finished == expected else
              "in progress: the numbers below will change as runs finish (the study command resumes it)")
    lines += ["", f"Study {status}. Variant runs finished: {finished} of {expected} (" + ", ".join(
        f"{v} {len(study.finished(*VARIANTS[v]))}" for v in variants) + ").", ""]
    return lines


def _finetune_section(variants: dict) -> list[str]:
    """The fine-tuning tables: mean ± CI, then IQM, of each variant's statistics."""
    lines = [f"## {FINETUNE_HEADING}", "",
             "Mean ± 95% confidence interval over seeds (no interval with one seed). *Final*: the last "
             "evaluation (deterministic policy); *AUC*: the area under the return curve divided by the "
             "frames (the curve's mean height; eval: the evaluations, train: the training episodes); "
             "*train success*: fraction of training episodes that succeeded.", ""]
    rows = [[v, str(len(m["final_return"])), fmt_mean_ci(m["final_return"]), fmt_mean_ci(m["final_success"]),
             fmt_mean_ci(m["auc_eval"]), fmt_mean_ci(m["auc_train"]), fmt_mean_ci(m["train_success"])]
            for v, m in variants.items()]
    header = ["variant", "seeds", "final return", "final success", "AUC return (eval)", "AUC return (train)",
              "train success"]
    lines += markdown_table(header, rows, "no fine-tuning run has finished yet")
    lines += ["", "Interquartile mean (IQM, the middle half of the seeds) with its 95% stratified-bootstrap "
              "interval (rliable, 2,000 resamples), as the field reports few seeds:", ""]
    lines += markdown_table(["variant", "seeds", "IQM AUC return (eval)", "IQM AUC return (train)",
                             "IQM final return"], iqm_rows(variants), "no fine-tuning run has finished yet")
    return lines


def _exploration_section(explore: dict) -> list[str]:
    """The pre-training exploration tables: mean ± CI, then IQM, of each curiosity agent's statistics."""
    lines = ["", f"## {PRETRAIN_HEADING}", "",
             "Per seed the mean over its pre-training episodes, then mean ± 95% CI over seeds. *Impacts*: "
             "(step, cube) pairs with an impact; *displacement*: summed xy distance of the cubes from their "
             "start at the episode's end (m); *sound*: fraction of steps with a sound event.", ""]
    rows = [[a, str(len(m["episodes"])), fmt_mean_ci(m["episodes"], 0), fmt_mean_ci(m["extrinsic_return"], 3),
             fmt_mean_ci(m["successes_per_100"], 1), fmt_mean_ci(m["impacts"]), fmt_mean_ci(m["cube_displacement"], 3),
             fmt_mean_ci(m["sound_fraction"], 3)] for a, m in explore.items()]
    header = ["agent", "seeds", "episodes", "extrinsic return", "successes per 100 episodes", "impacts",
              "displacement (m)", "sound"]
    lines += markdown_table(header, rows, "no pre-training run has finished yet")
    lines += ["", "Impacts, displacement and sound as interquartile means with their 95% stratified-bootstrap "
              "intervals:", ""]
    lines += markdown_table(["agent", "seeds", *(f"IQM {h}" for h in header[5:])],
                            iqm_rows(explore, tuple(name for name, _ in EXPLORE), (2, 3, 3)),
                            "no pre-training run has finished yet")
    return lines


def _claims_section(variants: dict, explore: dict, previous: Round) -> list[str]:
    """The claims table: each claim's numbers and verdict beside the previous round's."""
    lines = ["", f"## {CLAIMS_HEADING}", "",
             "Each claim, the difference it rests on (mean ± half-width of the 95% Welch interval), the "
             "probability of improvement P(first > second) over seeds with its 95% stratified-bootstrap "
             f"interval (0.5: no difference), this round's verdict (from the Welch interval), {previous.name}'s "
             f"({previous.before}) and whether the verdict changed. *Not shown* means the seeds do not "
             "separate the two sides.", ""]
    before = previous_verdicts(REPO / previous.page)
    rows = [[*c, before.get(c[0], "not checked"), verdict_changed(c[3], before.get(c[0]), previous.name)]
            for c in claims(variants, explore)]
    lines += markdown_table(["claim", "numbers (Welch)", "P(improvement)", "verdict", f"{previous.name} verdict",
                             "changed"], rows, "no claim has both its sides finished yet", numeric_from=6)
    return lines


def _diagnostics_section(study: Study) -> list[str]:
    """The fidelity diagnostics' tables: pre-training, then fine-tuning."""
    pre, fine = diagnostic_rows(study)
    lines = ["", "## Diagnostics", "",
             "Pre-training: the mean intrinsic reward of the batch's samples with and without sound, and the "
             "fraction of the actor's action components within 0.05 of a bound. Fine-tuning: the critic's mean "
             "Q on the first update's batch, 1,000 frames later and at the stage's end (a Q lies in [-2, 0.98]: "
             "-0.02 a step, +1 at success; above that the targets bootstrap from where they should not), and the "
             "saturated fraction over the first 1,000 frames of updates and over the stage. Mean ± 95% CI.", ""]
    lines += markdown_table(["agent", "seeds", "reward with sound", "reward without", "saturated actions"], pre,
                            "no pre-training run has finished yet")
    lines += [""] + markdown_table(["variant", "seeds", "Q at start", "Q after 1,000 frames", "Q at the end",
                                    "saturated (first 1,000)", "saturated (stage)"], fine,
                                   "no fine-tuning run has finished yet")
    return lines


def _previous_section(previous: Round, page: str) -> list[str]:
    """The previous round's heading, what it was, and its tables (``page``: the folder of the page
    being made, from the repository's root, where its links point from)."""
    rel = os.path.relpath(REPO / previous.page, REPO / page)
    lines = ["", f"## {previous.name.capitalize()} ({previous.before})", "", previous.about.format(rel=rel), ""]
    return lines + previous_sections(previous)


def results_markdown(study: Study, figures: list[str], page: str, figures_rel: str, command: str,
                     notes: str = "") -> str:
    """The text of the results page in the folder ``page`` (from the repository's root: its link to
    the previous round): provenance, tables, claims, figure links (``figures_rel``: the figures'
    folder relative to the page), ``notes`` (hand-written, verbatim) and the previous round
    (:func:`previous_round`). Nothing in it depends on when or where it is made, only on the runs."""
    previous = previous_round(study.preset)
    variants, explore = variant_rows(study), exploration_rows(study)
    lines = _heading(study, command)
    lines += _finetune_section(variants)
    lines += _exploration_section(explore)
    lines += _claims_section(variants, explore, previous)
    lines += _diagnostics_section(study)
    if notes:
        lines += ["", notes.strip()]
    lines += ["", "## Figures", ""]
    lines += [f"![{f}]({figures_rel}/{f})" for f in figures]
    lines += _previous_section(previous, page)
    return "\n".join(lines).rstrip("\n") + "\n"


def make_report(root: str | Path, preset: str, figures_dir: str | Path, results: str | Path, bins: int,
                command: str, notes: str | Path | None = None, page: str | Path = "docs") -> Path:
    """Write the figures and ``results`` (with the hand-written ``notes`` file, if it exists; ``page``:
    the page's folder in the repository, where its links point from); returns the results path."""
    import matplotlib

    matplotlib.use("Agg")
    study = Study.load(root, preset)
    if not study.runs:
        raise FileNotFoundError(f"no finished runs under {Path(root) / preset}; run python -m iscm_torchrl.study "
                                f"preset={preset} first")
    figures_dir, results = Path(figures_dir), Path(results)
    figures_dir.mkdir(parents=True, exist_ok=True)
    figures = []
    for name, draw in FIGURES.items():
        if draw(study, figures_dir / name, bins):
            figures.append(name)
        else:  # nothing to draw yet: a figure left by an earlier build would no longer be the runs'
            (figures_dir / name).unlink(missing_ok=True)
    results.parent.mkdir(parents=True, exist_ok=True)
    figures_rel = os.path.relpath(figures_dir.resolve(), results.parent.resolve())  # links from the markdown
    notes_path = Path(notes) if notes else None
    text = notes_path.read_text() if notes_path is not None and notes_path.exists() else ""
    results.write_text(results_markdown(study, figures, str(page), figures_rel, command, text))
    return results


def check_same_preset(results: Path, preset: str) -> None:
    """Raise ConfigError where ``results`` holds another preset's page (one preset's page is never
    overwritten by another's report: ``page=docs/<preset>``)."""
    head, _, tail = TITLE.partition("{}")
    first = results.read_text().split("\n", 1)[0] if results.is_file() else ""
    if first.startswith(head) and first.endswith(tail) and first != TITLE.format(preset):
        raise ConfigError(f"results {results} holds the page of preset={first[len(head):-len(tail)]}; pass "
                          f"page=docs/{preset} (or results=<file>) for preset={preset}")


def run_report(cfg: DictConfig) -> None:
    """``python -m iscm_torchrl.report``: check ``cfg`` (configs/report.yaml; a bad value raises
    ConfigError naming it; the ranges, hydra_command's), then run and print what was done."""
    command = f"python -m iscm_torchrl.report preset={cfg.preset.name}" + (
        "" if cfg.page == "docs" else f" page={cfg.page}")
    check_writable_dir(Path(cfg.figures_dir), "figures_dir")
    check_output_file(Path(cfg.results), "results", make_folder=True)
    check_same_preset(Path(cfg.results), cfg.preset.name)
    try:
        path = make_report(cfg.root, cfg.preset.name, cfg.figures_dir, cfg.results, cfg.bins, command, cfg.notes,
                           cfg.page)
    except FileNotFoundError as e:
        raise ConfigError(str(e)) from None
    print(f"wrote {path} and the figures in {cfg.figures_dir}")
