"""The study's figures, tables and claim checks, from its runs' committed small files.

``python -m iscm_torchrl.report preset=study`` reads ``<root>/<preset>/<agent>/seed<seed>/``
(default root ``results/``, where the study copies each run's config, summary, provenance and CSV
logs as each stage finishes; a run directory of :mod:`iscm_torchrl.study` has the same layout) and
writes, the same bytes from the same inputs:

- ``fig2_pretrain_extrinsic.png``: extrinsic episode return monitored (never used) during
  pre-training, ICM vs ISCM (the paper's Fig. 2);
- ``fig3_finetune.png``: fine-tuning episode return of DDPG, ICM, ICM-PR, ISCM, ISCM-PR (Fig. 3);
- ``fig4_discriminator_vs_regressor.png``: ISCM and ISCM-PR against ISCM/Reg and ISCM/Reg-PR (Fig. 4);
- ``fig5_exploration.png``: impacts per episode, cube displacement and fraction of steps with
  sound during pre-training, per curiosity agent;
- ``fig6_aggregate.png``: the interquartile mean (IQM) of each variant's fine-tuning AUC and final
  return, with 95% stratified-bootstrap intervals (rliable);
- ``results.md``: the tables (mean and 95% Student-t interval over seeds; IQM and bootstrap
  intervals), the paper's claims checked by a Welch interval and by the probability of
  improvement, beside round 1's verdicts (``docs/round1/results.md``), the fidelity diagnostics,
  the commands, the commits and the machines.

Curves: each seed's episodes are averaged in ``bins`` equal frame windows, then the seeds are
averaged; the band is the 95% percentile-bootstrap interval of that mean over seeds (no band with
one seed). Only finished stages (in ``summary.json``) are used.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import hydra
import numpy as np
from omegaconf import DictConfig

from iscm_torchrl.config_check import (ConfigError, check_output_file, check_writable_dir, exit_on_config_error,
                                       run_checked)
from iscm_torchrl.rl_stats import bootstrap_mean_band, iqm_interval, probability_of_improvement
from iscm_torchrl.study import AGENT_STAGES, VARIANTS

# The paper's colours: ICM orange, ISCM green, ISCM/Reg red, DDPG grey; -PR dashed.
COLOURS = {"ddpg": "0.45", "ddpg_enc": "0.7", "icm": "tab:orange", "iscm": "tab:green", "iscm_reg": "tab:red"}
AGENT_LABELS = {"icm": "ICM", "iscm": "ISCM", "iscm_reg": "ISCM/Reg"}
FIG3 = ("DDPG", "DDPG-Enc", "ICM", "ICM-PR", "ISCM", "ISCM-PR")
ROUND1 = Path(__file__).resolve().parents[1] / "docs" / "round1" / "results.md"
FIG4 = ("ISCM", "ISCM-PR", "ISCM/Reg", "ISCM/Reg-PR")
EXPLORE = (("impacts", "impacts per episode"), ("cube_displacement", "cube displacement per episode (m)"),
           ("sound_fraction", "fraction of steps with sound"))


def read_scalar(run: Path, stage: str, name: str) -> np.ndarray:
    """A logged metric as [K, 2] (frames, value); empty [0, 2] where it was not logged."""
    path = run / "logs" / stage / "scalars" / f"{name}.csv"
    if not path.exists():
        return np.zeros((0, 2))
    rows = [ln.split(",") for ln in path.read_text().splitlines() if ln]
    return np.array(rows, dtype=np.float64).reshape(-1, 2)


def mean_ci(values) -> tuple[float, float]:
    """Mean and the half-width of its 95% Student-t confidence interval (NaN for one value)."""
    from scipy import stats

    v = np.asarray(values, dtype=np.float64)
    v = v[~np.isnan(v)]
    if len(v) == 0:
        return float("nan"), float("nan")
    if len(v) == 1:
        return float(v[0]), float("nan")
    return float(v.mean()), float(stats.t.ppf(0.975, len(v) - 1) * v.std(ddof=1) / np.sqrt(len(v)))


def binned(curve: np.ndarray, total: int, bins: int) -> np.ndarray:
    """Mean value in each of ``bins`` equal frame windows of [0, total] ([bins], NaN where empty)."""
    idx = np.clip((curve[:, 0] - 1) * bins // total, 0, bins - 1).astype(int)
    sums = np.bincount(idx, curve[:, 1], minlength=bins)
    counts = np.bincount(idx, minlength=bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


def auc(curve: np.ndarray, total: int) -> float:
    """Area under a (frames, value) curve over [0, total] divided by ``total``: the curve's mean
    height, held flat before the first and after the last point. Values logged at the same frame
    (the episodes of one collected batch) are averaged first."""
    if len(curve) == 0:
        return float("nan")
    frames, index = np.unique(curve[:, 0], return_inverse=True)
    values = np.bincount(index, curve[:, 1]) / np.bincount(index)
    x = np.concatenate([[0.0], frames, [float(total)]])
    y = np.concatenate([values[:1], values, values[-1:]])
    return float(((x[1:] - x[:-1]) * (y[1:] + y[:-1]) / 2).sum() / total)


@dataclass
class Study:
    """The finished stages of a study's runs: ``runs[agent][seed]`` = run directory."""

    root: Path
    preset: str
    runs: dict[str, dict[int, Path]]

    @classmethod
    def load(cls, root: str | Path, preset: str) -> "Study":
        base = Path(root) / preset
        runs: dict[str, dict[int, Path]] = {}
        for agent in AGENT_STAGES:
            for path in sorted((base / agent).glob("seed*")):
                if path.name[4:].isdigit() and (path / "summary.json").exists():
                    runs.setdefault(agent, {})[int(path.name[4:])] = path
        return cls(Path(root), preset, runs)

    def finished(self, agent: str, stage: str) -> dict[int, Path]:
        """Seed -> run directory of the runs of ``agent`` whose ``stage`` finished."""
        out = {}
        for seed, path in self.runs.get(agent, {}).items():
            if stage in json.loads((path / "summary.json").read_text()):
                out[seed] = path
        return out

    def starts(self) -> list[dict]:
        """Every recorded start of every run (``provenance.json``: commit, machine, argv)."""
        out = []
        for runs in self.runs.values():
            for path in runs.values():
                f = path / "provenance.json"
                out += json.loads(f.read_text()) if f.exists() else []
        return out

    def seeds(self) -> int:
        """The study's number of seeds: the widest ``seed=`` sweep among the commands that started
        its runs (``provenance.json``; a run may also have been started alone, ``seed=0``), else one
        more than the largest seed found."""
        sweeps = [len(a[5:].split(",")) for start in self.starts() for a in start.get("argv", [])
                  if a.startswith("seed=")]
        return max(sweeps) if sweeps else 1 + max(seed for runs in self.runs.values() for seed in runs)

    def frames(self, stage: str) -> int:
        """The stage's frame count (from any finished run's summary)."""
        for agent in AGENT_STAGES:
            for path in self.finished(agent, stage).values():
                return int(json.loads((path / "summary.json").read_text())[stage]["frames"])
        return 0

    def provenance(self) -> tuple[set[str], set[str]]:
        """The commits and machines that made the runs."""
        starts = self.starts()
        return {s["commit"] for s in starts}, {s["machine"] for s in starts}


# -- numbers --------------------------------------------------------------------------------------
def variant_rows(study: Study) -> dict[str, dict[str, list[float]]]:
    """Per variant, per metric, one value a seed: final eval return and success, AUC of the eval
    and training returns, success rate over the training episodes."""
    rows = {}
    for variant, (agent, stage) in VARIANTS.items():
        total = study.frames(stage)
        metrics: dict[str, list[float]] = {k: [] for k in ("final_return", "final_success", "auc_eval",
                                                           "auc_train", "train_success")}
        for path in study.finished(agent, stage).values():
            summary = json.loads((path / "summary.json").read_text())[stage]
            metrics["final_return"].append(summary["final_return"])
            metrics["final_success"].append(summary["final_success"])
            metrics["auc_eval"].append(auc(read_scalar(path, stage, "eval/return"), total))
            metrics["auc_train"].append(auc(read_scalar(path, stage, "train/episode_reward"), total))
            metrics["train_success"].append(float(np.mean(read_scalar(path, stage, "train/success")[:, 1])))
        if metrics["final_return"]:
            rows[variant] = metrics
    return rows


def exploration_rows(study: Study) -> dict[str, dict[str, list[float]]]:
    """Per curiosity agent, per pre-training statistic, one mean over the episodes a seed."""
    rows = {}
    for agent in AGENT_LABELS:
        runs = study.finished(agent, "pretrain")
        if not runs:
            continue
        metrics: dict[str, list[float]] = {"episodes": [], "extrinsic_return": [], "successes_per_100": []}
        for name, _ in EXPLORE:
            metrics[name] = []
        for path in runs.values():
            reward = read_scalar(path, "pretrain", "train/episode_reward")[:, 1]
            metrics["episodes"].append(float(len(reward)))
            metrics["extrinsic_return"].append(float(reward.mean()))
            success = read_scalar(path, "pretrain", "train/success")[:, 1]
            metrics["successes_per_100"].append(100 * float(success.mean()))
            for name, _ in EXPLORE:
                v = read_scalar(path, "pretrain", f"explore/{name}")[:, 1]
                metrics[name].append(float(v.mean()) if len(v) else float("nan"))
        rows[AGENT_LABELS[agent]] = metrics
    return rows


def compare(a: list[float], b: list[float]) -> tuple[float, float]:
    """Mean of a minus mean of b, and the half-width of its 95% Welch confidence interval (NaN
    when either side has fewer than two seeds). NaN values (a statistic a run did not log) are
    left out."""
    from scipy import stats

    a, b = (np.asarray(x, dtype=np.float64) for x in (a, b))
    a, b = a[~np.isnan(a)], b[~np.isnan(b)]
    if len(a) == 0 or len(b) == 0:
        return float("nan"), float("nan")
    diff = float(a.mean() - b.mean())
    if len(a) < 2 or len(b) < 2:
        return diff, float("nan")
    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    se = np.sqrt(va + vb)
    if se == 0:
        return diff, 0.0
    dof = (va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1))
    return diff, float(stats.t.ppf(0.975, dof) * se)


def verdict(diff: float, half: float, expect: str) -> str:
    """How a difference (with its CI half-width) bears on a claim that it is ``"positive"`` or
    ``"zero"`` (comparable). With 3 seeds an interval is wide: "no difference detected" is not
    evidence of equivalence, and the verdict says so."""
    if np.isnan(diff):
        return "no data"
    if np.isnan(half):
        if expect == "zero":
            return "fewer than 2 seeds a side: no interval"
        direction = "in the claimed direction" if diff > 0 else "zero" if diff == 0 else "against the claim"
        return f"fewer than 2 seeds a side: no interval; the difference is {direction}"
    lo, hi = diff - half, diff + half
    if expect == "zero":
        return ("consistent: no difference detected (the interval contains 0; not a test of equivalence)"
                if lo <= 0 <= hi else "does not hold (the interval excludes 0)")
    if lo > 0:
        return "holds (the interval is above 0)"
    if hi < 0:
        return "does not hold (the interval is below 0: the opposite)"
    points = "the claimed way" if diff > 0 else "nowhere: it is zero" if diff == 0 else "the other way"
    return f"not shown (the interval contains 0); the mean difference points {points}"


VERDICT_KINDS = ("holds", "does not hold", "not shown", "consistent")


def verdict_changed(now: str, before: str | None) -> str:
    """Whether a claim's verdict changed between round 1 (``before``; ``None`` where round 1 did
    not check it) and this round (``now``), by its kind (holds, does not hold, not shown,
    consistent): ``"yes"``, ``"no"``, or why it cannot be said yet."""
    if before is None:
        return "not checked in round 1"
    kind_now, kind_before = (next((k for k in VERDICT_KINDS if v.startswith(k)), None) for v in (now, before))
    if kind_now is None:
        return "not yet (no interval this round)"
    return "no" if kind_now == kind_before else "yes"


def _interval(point: float, low: float, high: float, digits: int = 2) -> str:
    if np.isnan(point):
        return "n/a"
    return f"{point:.{digits}f}" + ("" if np.isnan(low) else f" [{low:.{digits}f}, {high:.{digits}f}]")


def claims(variants: dict, explore: dict) -> list[tuple[str, str, str, str]]:
    """The paper's claims as (claim, Welch numbers, probability of improvement, verdict), where
    the study has both sides. The verdict reads the Welch interval."""
    out = []

    def check(text: str, a: list[float], b: list[float], label: str, expect: str = "positive") -> None:
        diff, half = compare(a, b)
        seeds = [int(np.count_nonzero(~np.isnan(np.asarray(x, dtype=np.float64)))) for x in (a, b)]
        numbers = f"{label}: {diff:+.3f}" + ("" if np.isnan(half) else f" ± {half:.3f}") + \
            f" ({seeds[0]} vs {seeds[1]} seeds)"
        out.append((text, numbers, _interval(*probability_of_improvement(a, b)), verdict(diff, half, expect)))

    if "ICM" in explore and "ISCM" in explore:
        check("Fig. 2: ISCM collects more extrinsic reward than ICM during pre-training",
              explore["ISCM"]["extrinsic_return"], explore["ICM"]["extrinsic_return"],
              "mean pre-training episode return, ISCM - ICM")
        check("Sec. IV: with sound the agent interacts more with the objects",
              explore["ISCM"]["impacts"], explore["ICM"]["impacts"], "impacts per episode, ISCM - ICM")
    pre = [v for v in ("ICM", "ICM-PR", "ISCM", "ISCM-PR") if v in variants]
    if "DDPG" in variants:
        for v in pre:
            check(f"Fig. 3: {v} above DDPG from scratch (the paper: far above)", variants[v]["auc_train"],
                  variants["DDPG"]["auc_train"], f"fine-tuning AUC return, {v} - DDPG")
    pairs = [("ISCM", "ICM", "Fig. 3: ISCM above ICM"), ("ISCM-PR", "ICM-PR", "Fig. 3: ISCM-PR above ICM-PR"),
             ("ICM", "ICM-PR", "Fig. 3: pre-trained policies help (ICM above ICM-PR)"),
             ("ISCM", "ISCM-PR", "Fig. 3: pre-trained policies help (ISCM above ISCM-PR)")]
    for a, b, text in pairs:
        if a in variants and b in variants:
            check(text, variants[a]["auc_train"], variants[b]["auc_train"], f"fine-tuning AUC return, {a} - {b}")
    for a, b in (("ISCM", "ISCM/Reg"), ("ISCM-PR", "ISCM/Reg-PR")):
        if a in variants and b in variants:
            check(f"Fig. 4: discriminator and regressor comparable ({a} vs {b})", variants[a]["auc_train"],
                  variants[b]["auc_train"], f"fine-tuning AUC return, {a} - {b}", expect="zero")
    return out


def iqm_rows(rows: dict, keys: tuple[str, ...] = ("auc_eval", "auc_train", "final_return"),
             digits: tuple[int, ...] = (2, 2, 2)) -> list[list[str]]:
    """Per variant (or agent) of ``rows``: its seeds and the IQM [95% stratified-bootstrap interval]
    of each statistic in ``keys`` (one value a seed), with ``digits`` decimals each."""
    return [[v, str(len(m[keys[0]])), *(_interval(*iqm_interval(m[k]), d) for k, d in zip(keys, digits, strict=True))]
            for v, m in rows.items()]


def _mean_over(curve: np.ndarray, start: float = -np.inf, stop: float = np.inf) -> float:
    v = curve[(curve[:, 0] > start) & (curve[:, 0] <= stop), 1] if len(curve) else np.zeros(0)
    v = v[~np.isnan(v)]
    return float(v.mean()) if len(v) else float("nan")


def diagnostic_rows(study: Study) -> tuple[list[list[str]], list[list[str]]]:
    """The fidelity diagnostics: per curiosity agent, the mean intrinsic reward of pre-training's
    samples with and without sound; per fine-tuning variant, the critic's mean Q at its first update,
    1,000 frames later and at its last log, and the fraction of saturated actions over its first
    1,000 frames of updates and over the whole stage. Mean ± 95% CI over seeds."""
    pre = []
    for agent, label in AGENT_LABELS.items():
        runs = study.finished(agent, "pretrain").values()
        if runs:
            sound = [_mean_over(read_scalar(r, "pretrain", "train/intrinsic_reward_sound")) for r in runs]
            silent = [_mean_over(read_scalar(r, "pretrain", "train/intrinsic_reward_silent")) for r in runs]
            sat = [_mean_over(read_scalar(r, "pretrain", "train/action_saturation")) for r in runs]
            pre.append([label, str(len(sound)), _fmt(sound, 3), _fmt(silent, 3), _fmt(sat, 3)])
    fine = []
    for variant, (agent, stage) in VARIANTS.items():
        runs = study.finished(agent, stage).values()
        if not runs:
            continue
        q = [json.loads((r / "summary.json").read_text())[stage].get("q_value", {}) for r in runs]
        start = [qq.get("start", float("nan")) for qq in q]
        later = [qq.get("after_1000", float("nan")) for qq in q]
        end = [c[-1, 1] if len(c) else float("nan") for c in (read_scalar(r, stage, "train/q_value") for r in runs)]
        sat = [read_scalar(r, stage, "train/action_saturation") for r in runs]
        first = [_mean_over(c, stop=c[0, 0] + 1000) if len(c) else float("nan") for c in sat]
        fine.append([variant, str(len(q)), _fmt(start, 3), _fmt(later, 3), _fmt(end, 3), _fmt(first, 3),
                     _fmt([_mean_over(c) for c in sat], 3)])
    return pre, fine


def round1_sections() -> list[str]:
    """Round 1's tables (``docs/round1/results.md``, as they were), headings one level down."""
    if not ROUND1.exists():
        return ["(docs/round1/results.md is missing)"]
    text = ROUND1.read_text().split("\n## ")[1:]
    keep = [sec for sec in text if sec.startswith(("Fine-tuning", "Pre-training", "The paper's claims"))]
    return [line for sec in keep for line in ("### " + sec.strip()).splitlines() + [""]]


def round1_verdicts() -> dict[str, str]:
    """Round 1's verdict for each claim (its claims table), by the claim's text."""
    if not ROUND1.exists():
        return {}
    rows = [ln.strip("|").split(" | ") for ln in ROUND1.read_text().splitlines() if ln.startswith("| Fig.")
            or ln.startswith("| Sec.")]
    return {r[0].strip(): r[-1].strip() for r in rows}


def figure_aggregate(variants: dict, path: Path) -> bool:
    """IQM with 95% bootstrap intervals of each variant's fine-tuning AUC (train) and final return."""
    import matplotlib.pyplot as plt

    if not variants:
        return False
    names = list(variants)
    fig, axes = plt.subplots(1, 2, figsize=(9, 0.45 * len(names) + 1.2), sharey=True)
    for ax, (key, label) in zip(axes, (("auc_train", "fine-tuning AUC return (train)"),
                                       ("final_return", "final evaluation return"))):
        for i, v in enumerate(names):
            point, low, high = iqm_interval(variants[v][key])
            agent = VARIANTS[v][0]
            if not np.isnan(low):
                ax.plot([low, high], [i, i], color=COLOURS[agent], lw=6, alpha=0.4, solid_capstyle="butt")
            ax.plot([point], [i], "|", color="k", ms=14)
        ax.set(xlabel=f"IQM of {label}", xlim=(-1.05, 1.05))
    axes[0].set_yticks(range(len(names)), names)
    axes[0].invert_yaxis()
    fig.suptitle("IQM with 95% stratified-bootstrap intervals (rliable)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return True


# -- figures --------------------------------------------------------------------------------------
def _band(ax, runs: dict[int, Path], stage: str, metric: str, total: int, bins: int, label: str, colour: str,
          dashed: bool) -> None:
    per_seed = np.stack([binned(read_scalar(p, stage, metric), total, bins) for p in runs.values()])
    mean, low, high = bootstrap_mean_band(per_seed)
    x = (np.arange(bins) + 0.5) * total / bins
    ok = ~np.isnan(mean)  # a window shorter than a collected batch can be empty
    ax.plot(x[ok], mean[ok], color=colour, ls="--" if dashed else "-", marker="o", ms=2.5,
            label=f"{label} (n={len(runs)})")
    ok &= ~np.isnan(low)
    if ok.any():
        ax.fill_between(x[ok], low[ok], high[ok], color=colour, alpha=0.15, lw=0)


def figure_curves(study: Study, variants: tuple[str, ...], title: str, path: Path, bins: int) -> bool:
    """Fine-tuning episode return of ``variants``; False (nothing written) if none finished."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    drawn = False
    for v in variants:
        agent, stage = VARIANTS[v]
        runs = study.finished(agent, stage)
        if runs:
            _band(ax, runs, stage, "train/episode_reward", study.frames(stage), bins, v, COLOURS[agent],
                  v.endswith("-PR") or v.startswith("DDPG"))
            drawn = True
    if drawn:
        ax.set(xlabel="fine-tuning frames", ylabel="episode return", title=title)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(path, dpi=120)
    plt.close(fig)
    return drawn


def figure_pretrain(study: Study, metrics: tuple[tuple[str, str], ...], agents: tuple[str, ...], title: str,
                    path: Path, bins: int) -> bool:
    """Pre-training curves of ``metrics`` (one panel each) for ``agents``; False if none finished."""
    import matplotlib.pyplot as plt

    total = study.frames("pretrain")
    fig, axes = plt.subplots(1, len(metrics), figsize=(5 * len(metrics), 3.6), squeeze=False)
    drawn = False
    for ax, (metric, ylabel) in zip(axes[0], metrics):
        for agent in agents:
            runs = study.finished(agent, "pretrain")
            if runs and all(len(read_scalar(p, "pretrain", metric)) for p in runs.values()):
                _band(ax, runs, "pretrain", metric, total, bins, AGENT_LABELS[agent], COLOURS[agent], False)
                drawn = True
        ax.set(xlabel="pre-training frames", ylabel=ylabel)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    if drawn:
        fig.suptitle(title)
        fig.tight_layout()
        fig.savefig(path, dpi=120)
    plt.close(fig)
    return drawn


# -- the document ---------------------------------------------------------------------------------
def _fmt(values: list[float], digits: int = 2) -> str:
    m, h = mean_ci(values)
    if np.isnan(m):
        return "n/a"
    return f"{m:.{digits}f}" if np.isnan(h) else f"{m:.{digits}f} ± {h:.{digits}f}"


def markdown_table(header: list[str], rows: list[list[str]], empty: str = "none",
                   numeric_from: int = 1) -> list[str]:
    """A markdown table (columns from ``numeric_from`` on right-aligned); one row saying ``empty``
    when there are no rows."""
    lines = ["| " + " | ".join(header) + " |",
             "|" + "|".join("---:" if i >= numeric_from else "---" for i in range(len(header))) + "|"]
    rows = rows or [[f"({empty})"] + [""] * (len(header) - 1)]
    return lines + ["| " + " | ".join(row) + " |" for row in rows]


def results_markdown(study: Study, figures: list[str], figures_rel: str, command: str, notes: str = "") -> str:
    """The text of ``results.md``: provenance, tables, claims, figure links (``figures_rel``:
    the figures' folder relative to the document), ``notes`` (hand-written, verbatim) and round 1.
    Nothing in it depends on when or where it is made, only on the runs."""
    variants, explore = variant_rows(study), exploration_rows(study)
    commits, machines = study.provenance()
    cfg_path = next((p / "config.yaml" for runs in study.runs.values() for p in runs.values()), None)
    preset = {}
    if cfg_path is not None:
        from omegaconf import OmegaConf

        preset = OmegaConf.to_container(OmegaConf.load(cfg_path)).get("preset", {})
    lines = [
        "# Results: the paper's study at the `%s` preset" % study.preset, "",
        f"Made by `{command}` from the runs' files in `{study.root / study.preset}` (committed: a clone "
        "rebuilds this page and its figures byte for byte), which the study command below made.", "",
        "```", f"python -m iscm_torchrl.study preset={study.preset} seeds={study.seeds()}", command, "```", "",
        "- Runs made by commit(s): " + (", ".join(f"`{c}`" for c in sorted(commits)) or "not recorded"),
        "- Machine(s): " + ("; ".join(sorted(machines)) or "not recorded"),
    ]
    if preset:
        lines.append(f"- Scale: {preset.get('pretrain_frames')} pre-training and {preset.get('finetune_frames')} "
                     f"fine-tuning frames a run, `{preset.get('encoder')}` encoder, batch {preset.get('batch_size')} "
                     "(the paper: 200K and 30K frames, 4 seeds, the 39,200-feature encoder).")
    finished = sum(len(study.finished(*VARIANTS[v])) for v in VARIANTS)
    expected = len(VARIANTS) * study.seeds()
    status = ("complete" if finished == expected else
              "in progress: the numbers below will change as runs finish (the study command resumes it)")
    lines += ["", f"Study {status}. Variant runs finished: {finished} of {expected} (" + ", ".join(
        f"{v} {len(study.finished(*VARIANTS[v]))}" for v in VARIANTS) + ").", ""]
    lines += ["## Fine-tuning (task `push_out_ceramic`, sound off, encoder frozen)", "",
              "Mean ± 95% confidence interval over seeds (no interval with one seed). *Final*: the last "
              "evaluation (deterministic policy); *AUC*: the area under the return curve divided by the "
              "frames (the curve's mean height; eval: the evaluations, train: the training episodes); "
              "*train success*: fraction of training episodes that succeeded.", ""]
    rows = [[v, str(len(m["final_return"])), _fmt(m["final_return"]), _fmt(m["final_success"]), _fmt(m["auc_eval"]),
             _fmt(m["auc_train"]), _fmt(m["train_success"])] for v, m in variants.items()]
    header = ["variant", "seeds", "final return", "final success", "AUC return (eval)", "AUC return (train)",
              "train success"]
    lines += markdown_table(header, rows, "no fine-tuning run has finished yet")
    lines += ["", "Interquartile mean (IQM, the middle half of the seeds) with its 95% stratified-bootstrap "
              "interval (rliable, 2,000 resamples), as the field reports few seeds:", ""]
    lines += markdown_table(["variant", "seeds", "IQM AUC return (eval)", "IQM AUC return (train)",
                             "IQM final return"], iqm_rows(variants), "no fine-tuning run has finished yet")
    lines += ["", "## Pre-training exploration (task `push_out_three`, with sound; extrinsic reward never used)", "",
              "Per seed the mean over its pre-training episodes, then mean ± 95% CI over seeds. *Impacts*: "
              "(step, cube) pairs with an impact; *displacement*: summed xy distance of the cubes from their "
              "start at the episode's end (m); *sound*: fraction of steps with a sound event.", ""]
    rows = [[a, str(len(m["episodes"])), _fmt(m["episodes"], 0), _fmt(m["extrinsic_return"], 3),
             _fmt(m["successes_per_100"], 1), _fmt(m["impacts"]), _fmt(m["cube_displacement"], 3),
             _fmt(m["sound_fraction"], 3)] for a, m in explore.items()]
    header = ["agent", "seeds", "episodes", "extrinsic return", "successes per 100 episodes", "impacts",
              "displacement (m)", "sound"]
    lines += markdown_table(header, rows, "no pre-training run has finished yet")
    lines += ["", "Impacts, displacement and sound as interquartile means with their 95% stratified-bootstrap "
              "intervals:", ""]
    lines += markdown_table(["agent", "seeds", *(f"IQM {h}" for h in header[5:])],
                            iqm_rows(explore, tuple(name for name, _ in EXPLORE), (2, 3, 3)),
                            "no pre-training run has finished yet")
    lines += ["", "## The paper's claims at this scale", "",
              "Each claim, the difference it rests on (mean ± half-width of the 95% Welch interval), the "
              "probability of improvement P(first > second) over seeds with its 95% stratified-bootstrap "
              "interval (0.5: no difference), this round's verdict (from the Welch interval), round 1's "
              "(before the fidelity fixes) and whether the verdict changed. *Not shown* means the seeds do not "
              "separate the two sides.", ""]
    before = round1_verdicts()
    rows = [[*c, before.get(c[0], "not checked"), verdict_changed(c[3], before.get(c[0]))]
            for c in claims(variants, explore)]
    lines += markdown_table(["claim", "numbers (Welch)", "P(improvement)", "verdict", "round 1 verdict", "changed"],
                            rows, "no claim has both its sides finished yet", numeric_from=6)
    pre, fine = diagnostic_rows(study)
    lines += ["", "## Diagnostics", "",
              "Pre-training: the mean intrinsic reward of the batch's samples with and without sound, and the "
              "fraction of the actor's action components within 0.05 of a bound. Fine-tuning: the critic's mean "
              "Q on the first update's batch, 1,000 frames later and at the stage's end (a Q lies in [-2, 0.98]: -0.02 a "
              "step, +1 at success; above that the targets bootstrap from where they should not), and the "
              "saturated fraction over the first 1,000 frames of updates and over the stage. Mean ± 95% CI.", ""]
    lines += markdown_table(["agent", "seeds", "reward with sound", "reward without", "saturated actions"], pre,
                            "no pre-training run has finished yet")
    lines += [""] + markdown_table(["variant", "seeds", "Q at start", "Q after 1,000 frames", "Q at the end",
                                    "saturated (first 1,000)", "saturated (stage)"], fine,
                                   "no fine-tuning run has finished yet")
    if notes:
        lines += ["", notes.strip()]
    lines += ["", "## Figures", ""]
    lines += [f"![{f}]({figures_rel}/{f})" for f in figures]
    lines += ["", "## Round 1 (before the fidelity fixes)", "",
              "The first study (3 seeds, 10,000 fine-tuning frames, the agent of the paper's text and URLB "
              "rather than of its code), its numbers as they were; its runs are gone, its page and figures "
              "are in [docs/round1/](round1/results.md).", ""]
    lines += round1_sections()
    return "\n".join(lines).rstrip("\n") + "\n"


def make_report(root: str | Path, preset: str, figures_dir: str | Path, results: str | Path, bins: int,
                command: str, notes: str | Path | None = None) -> Path:
    """Write the figures and ``results`` (with the hand-written ``notes`` file, if it exists);
    returns the results path."""
    import matplotlib

    matplotlib.use("Agg")
    study = Study.load(root, preset)
    if not study.runs:
        raise FileNotFoundError(f"no finished runs under {Path(root) / preset}; run python -m iscm_torchrl.study "
                                f"preset={preset} first")
    figures_dir, results = Path(figures_dir), Path(results)
    figures_dir.mkdir(parents=True, exist_ok=True)
    figures = []
    jobs = [
        ("fig2_pretrain_extrinsic.png", lambda p: figure_pretrain(
            study, (("train/episode_reward", "extrinsic episode return (monitored)"),), ("icm", "iscm"),
            "Fig. 2: extrinsic reward during pre-training", p, bins)),
        ("fig3_finetune.png", lambda p: figure_curves(study, FIG3, "Fig. 3: fine-tuning", p, bins)),
        ("fig4_discriminator_vs_regressor.png", lambda p: figure_curves(
            study, FIG4, "Fig. 4: discriminator vs regressor", p, bins)),
        ("fig5_exploration.png", lambda p: figure_pretrain(
            study, tuple((f"explore/{n}", label) for n, label in EXPLORE), tuple(AGENT_LABELS),
            "Exploration during pre-training", p, bins)),
        ("fig6_aggregate.png", lambda p: figure_aggregate(variant_rows(study), p)),
    ]
    for name, draw in jobs:
        if draw(figures_dir / name):
            figures.append(name)
        else:  # nothing to draw yet: a figure left by an earlier build would no longer be the runs'
            (figures_dir / name).unlink(missing_ok=True)
    results.parent.mkdir(parents=True, exist_ok=True)
    figures_rel = os.path.relpath(figures_dir.resolve(), results.parent.resolve())  # links from the markdown
    notes_path = Path(notes) if notes else None
    text = notes_path.read_text() if notes_path is not None and notes_path.exists() else ""
    results.write_text(results_markdown(study, figures, figures_rel, command, text))
    return results


@hydra.main(config_path="configs", config_name="report", version_base="1.3")
@exit_on_config_error
def _main(cfg: DictConfig) -> None:
    command = f"python -m iscm_torchrl.report preset={cfg.preset.name}"
    if cfg.bins < 1:
        raise ConfigError(f"bins must be a whole number of at least 1, got {cfg.bins!r}")
    check_writable_dir(Path(cfg.figures_dir), "figures_dir")
    check_output_file(Path(cfg.results), "results", make_folder=True)
    try:
        path = make_report(cfg.root, cfg.preset.name, cfg.figures_dir, cfg.results, cfg.bins, command, cfg.notes)
    except FileNotFoundError as e:
        raise ConfigError(str(e)) from None
    print(f"wrote {path} and the figures in {cfg.figures_dir}")


def main() -> None:
    run_checked(_main, "report")


if __name__ == "__main__":
    main()
