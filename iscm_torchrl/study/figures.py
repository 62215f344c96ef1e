"""The study's figures, drawn with matplotlib from its runs.

:func:`figure_curves`: fine-tuning episode return of some variants (the paper's Figs. 3 and 4);
:func:`figure_pretrain`: pre-training curves of some metrics per curiosity agent (Fig. 2 and the
exploration figure); :func:`figure_aggregate`: each variant's IQM with its bootstrap interval.
:func:`_band` draws one curve (the mean over seeds of each seed's binned curve) with its 95%
bootstrap band, in the paper's colours (:data:`~iscm_torchrl.study.variants.COLOURS`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from iscm_torchrl.study.rl_stats import bootstrap_mean_band, iqm_interval
from iscm_torchrl.study.runs import Study, binned
from iscm_torchrl.study.variants import AGENT_LABELS, COLOURS, VARIANTS


def _band(ax, study: Study, runs: dict[int, Path], stage: str, metric: str, total: int, bins: int, label: str,
          colour: str, dashed: bool) -> None:
    per_seed = np.stack([binned(study.scalar(p, stage, metric), total, bins) for p in runs.values()])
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
            _band(ax, study, runs, stage, "train/episode_reward", study.frames(stage), bins, v, COLOURS[agent],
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
            if runs and all(len(study.scalar(p, "pretrain", metric)) for p in runs.values()):
                _band(ax, study, runs, "pretrain", metric, total, bins, AGENT_LABELS[agent], COLOURS[agent], False)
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
