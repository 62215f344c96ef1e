"""The paper's claims checked against the study, and the previous round's verdicts beside them.

:func:`compare` gives a difference of means with its 95% Welch interval, :func:`verdict` says how it
bears on a claim, :func:`claims` checks each of the paper's claims the study has both sides of (with
the probability of improvement; where the study has the control, the claims about interaction also
against uniform random actions, and the encoder against the one trained on random data), and
:func:`previous_verdicts` reads an earlier round's verdicts from its page so that
:func:`verdict_changed` can say whether a verdict changed, by its kind (:data:`VERDICT_KINDS`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from iscm_torchrl.study.rl_stats import probability_of_improvement
from iscm_torchrl.study.tables import fmt_interval
from iscm_torchrl.study.variants import RANDOM_ACTIONS

CLAIM_PREFIXES = ("Fig.", "Sec.", "Control:")  # how a claims table's rows begin
CLAIMS_HEADING = "The paper's claims at this scale"  # the claims section's heading on every round's page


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


def verdict_changed(now: str, before: str | None, previous: str = "round 1") -> str:
    """Whether a claim's verdict changed between the ``previous`` round (``before``; ``None`` where it
    did not check it) and this round (``now``), by its kind (holds, does not hold, not shown,
    consistent): ``"yes"``, ``"no"``, or why it cannot be said yet."""
    if before is None:
        return f"not checked in {previous}"
    kind_now, kind_before = (next((k for k in VERDICT_KINDS if v.startswith(k)), None) for v in (now, before))
    if kind_now is None:
        return "not yet (no interval this round)"
    return "no" if kind_now == kind_before else "yes"


def claims(variants: dict, explore: dict) -> list[tuple[str, str, str, str]]:
    """The paper's claims as (claim, Welch numbers, probability of improvement, verdict), where
    the study has both sides. The verdict reads the Welch interval."""
    out = []

    def check(text: str, a: list[float], b: list[float], label: str, expect: str = "positive") -> None:
        diff, half = compare(a, b)
        seeds = [int(np.count_nonzero(~np.isnan(np.asarray(x, dtype=np.float64)))) for x in (a, b)]
        numbers = f"{label}: {diff:+.3f}" + ("" if np.isnan(half) else f" ± {half:.3f}") + \
            f" ({seeds[0]} vs {seeds[1]} seeds)"
        out.append((text, numbers, fmt_interval(*probability_of_improvement(a, b)), verdict(diff, half, expect)))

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
    for agent in ("ICM", "ISCM"):  # the anchor of every claim about interaction
        if agent in explore and RANDOM_ACTIONS in explore:
            check(f"Fig. 2: {agent} collects more extrinsic reward during pre-training than {RANDOM_ACTIONS}",
                  explore[agent]["extrinsic_return"], explore[RANDOM_ACTIONS]["extrinsic_return"],
                  f"mean pre-training episode return, {agent} - random")
            for name, label in (("impacts", "impacts per episode"), ("cube_displacement", "cube displacement (m)")):
                check(f"Sec. IV: {agent} interacts more with the objects than {RANDOM_ACTIONS} ({label})",
                      explore[agent][name], explore[RANDOM_ACTIONS][name], f"{label}, {agent} - random")
    if "ICM-PR" in variants and "ICM-Random-PR" in variants:
        check("Control: curiosity's data makes a better encoder than random data (ICM-PR above ICM-Random-PR)",
              variants["ICM-PR"]["auc_train"], variants["ICM-Random-PR"]["auc_train"],
              "fine-tuning AUC return, ICM-PR - ICM-Random-PR")
    return out


def page_sections(page: Path) -> list[str]:
    """A results page's ``## `` sections, each from its heading's text on (none where the page is missing)."""
    return page.read_text().split("\n## ")[1:] if page.exists() else []


def previous_verdicts(page: Path) -> dict[str, str]:
    """An earlier round's verdict for each claim, by the claim's text: the ``verdict`` column of the
    claims table in its page's own claims section (not the tables of the rounds it quotes)."""
    section = next((s for s in page_sections(page) if s.partition("\n")[0] == CLAIMS_HEADING), "")
    rows = [ln.strip("|").split(" | ") for ln in section.splitlines() if ln.startswith("| ")]
    if not rows or rows[0][0].strip() != "claim":
        return {}
    col = [c.strip() for c in rows[0]].index("verdict")
    return {r[0].strip(): r[col].strip() for r in rows[1:] if r[0].strip().startswith(CLAIM_PREFIXES)}
