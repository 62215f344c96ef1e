"""The results page's rows and markdown tables.

Per fine-tuning variant (:func:`variant_rows`) and per curiosity agent's pre-training
(:func:`exploration_rows`), one value a seed of each statistic; their interquartile means with
stratified-bootstrap intervals (:func:`iqm_rows`); the fidelity diagnostics' rows
(:func:`diagnostic_rows`); the number formats (:func:`fmt_mean_ci`: mean ± 95% CI, :func:`fmt_interval`:
point [low, high]) and :func:`markdown_table`, which the benchmarks' output also uses.
"""

from __future__ import annotations

import numpy as np

from iscm_torchrl.study.rl_stats import iqm_interval
from iscm_torchrl.study.runs import Study, auc, mean_ci
from iscm_torchrl.study.variants import AGENT_LABELS, CONTROL_LABEL, RANDOM_ACTIONS, VARIANTS

EXPLORE = (("impacts", "impacts per episode"), ("cube_displacement", "cube displacement per episode (m)"),
           ("sound_fraction", "fraction of steps with sound"))


def variant_rows(study: Study) -> dict[str, dict[str, list[float]]]:
    """Per variant, per metric, one value a seed: final eval return and success, AUC of the eval
    and training returns, success rate over the training episodes."""
    rows = {}
    for variant, (agent, stage) in VARIANTS.items():
        total = study.frames(stage)
        metrics: dict[str, list[float]] = {k: [] for k in ("final_return", "final_success", "auc_eval",
                                                           "auc_train", "train_success")}
        for path in study.finished(agent, stage).values():
            summary = study.summary(path)[stage]
            metrics["final_return"].append(summary["final_return"])
            metrics["final_success"].append(summary["final_success"])
            metrics["auc_eval"].append(auc(study.scalar(path, stage, "eval/return"), total))
            metrics["auc_train"].append(auc(study.scalar(path, stage, "train/episode_reward"), total))
            metrics["train_success"].append(float(np.mean(study.scalar(path, stage, "train/success")[:, 1])))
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
            reward = study.scalar(path, "pretrain", "train/episode_reward")[:, 1]
            metrics["episodes"].append(float(len(reward)))
            metrics["extrinsic_return"].append(float(reward.mean()))
            success = study.scalar(path, "pretrain", "train/success")[:, 1]
            metrics["successes_per_100"].append(100 * float(success.mean()))
            for name, _ in EXPLORE:
                v = study.scalar(path, "pretrain", f"explore/{name}")[:, 1]
                metrics[name].append(float(v.mean()) if len(v) else float("nan"))
        rows[AGENT_LABELS[agent]] = metrics
    return rows


def fmt_mean_ci(values: list[float], digits: int = 2) -> str:
    """``mean ± half-width`` of the 95% Student-t interval over seeds (the mean alone with one seed)."""
    m, h = mean_ci(values)
    if np.isnan(m):
        return "n/a"
    return f"{m:.{digits}f}" if np.isnan(h) else f"{m:.{digits}f} ± {h:.{digits}f}"


def fmt_interval(point: float, low: float, high: float, digits: int = 2) -> str:
    """``point [low, high]`` (the point alone where there is no interval)."""
    if np.isnan(point):
        return "n/a"
    return f"{point:.{digits}f}" + ("" if np.isnan(low) else f" [{low:.{digits}f}, {high:.{digits}f}]")


def iqm_rows(rows: dict, keys: tuple[str, ...] = ("auc_eval", "auc_train", "final_return"),
             digits: tuple[int, ...] = (2, 2, 2)) -> list[list[str]]:
    """Per variant (or agent) of ``rows``: its seeds and the IQM [95% stratified-bootstrap interval]
    of each statistic in ``keys`` (one value a seed), with ``digits`` decimals each."""
    return [[v, str(len(m[keys[0]])),
             *(fmt_interval(*iqm_interval(m[k]), d) for k, d in zip(keys, digits, strict=True))]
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
            sound = [_mean_over(study.scalar(r, "pretrain", "train/intrinsic_reward_sound")) for r in runs]
            silent = [_mean_over(study.scalar(r, "pretrain", "train/intrinsic_reward_silent")) for r in runs]
            sat = [_mean_over(study.scalar(r, "pretrain", "train/action_saturation")) for r in runs]
            label = CONTROL_LABEL if label == RANDOM_ACTIONS else label  # the model's numbers, not the actions'
            pre.append([label, str(len(sound)), fmt_mean_ci(sound, 3), fmt_mean_ci(silent, 3), fmt_mean_ci(sat, 3)])
    fine = []
    for variant, (agent, stage) in VARIANTS.items():
        runs = study.finished(agent, stage).values()
        if not runs:
            continue
        q = [study.summary(r)[stage].get("q_value", {}) for r in runs]
        start = [qq.get("start", float("nan")) for qq in q]
        later = [qq.get("after_1000", float("nan")) for qq in q]
        end = [c[-1, 1] if len(c) else float("nan") for c in (study.scalar(r, stage, "train/q_value") for r in runs)]
        sat = [study.scalar(r, stage, "train/action_saturation") for r in runs]
        first = [_mean_over(c, stop=c[0, 0] + 1000) if len(c) else float("nan") for c in sat]
        fine.append([variant, str(len(q)), fmt_mean_ci(start, 3), fmt_mean_ci(later, 3), fmt_mean_ci(end, 3),
                     fmt_mean_ci(first, 3), fmt_mean_ci([_mean_over(c) for c in sat], 3)])
    return pre, fine


def markdown_table(header: list[str], rows: list[list[str]], empty: str = "none",
                   numeric_from: int = 1) -> list[str]:
    """A markdown table (columns from ``numeric_from`` on right-aligned); one row saying ``empty``
    when there are no rows."""
    lines = ["| " + " | ".join(header) + " |",
             "|" + "|".join("---:" if i >= numeric_from else "---" for i in range(len(header))) + "|"]
    rows = rows or [[f"({empty})"] + [""] * (len(header) - 1)]
    return lines + ["| " + " | ".join(row) + " |" for row in rows]
