"""``## The paper's claims``: each of the paper's ablation claims checked on our runs, by the
paired difference of two methods over the (task, seed) runs both have, with its 95 % interval."""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass

from pfm_benchmark.budgets import METHODS, PARAMETRIZATIONS
from pfm_benchmark.report.numbers import across_tasks, cell, k_value, main_value, short_label


@dataclass(frozen=True)
class Claim:
    """One of the paper's claims, checked on our runs: objective ``a`` against objective ``b`` at
    inference steps ``k`` ("default": each method's preset k; "most": the largest k swept).

    ``relation``: "equal" (the paper finds them within a point or two) or "ahead" (``a`` far
    ahead of ``b``)."""

    label: str
    a: str
    b: str
    k: int | str
    relation: str
    paper: str


PAPER_CLAIMS = (
    Claim("(b) CFM matches DDIM with many steps", "cfm", "ddim", "most", "equal", "67.8 vs 68.0 at k = 50"),
    Claim("(b) CFM far ahead of DDIM at k = 1", "cfm", "ddim", 1, "ahead", "36.8 vs 19.4"),
    Claim("(b) CFM far ahead of DDIM at k = 2", "cfm", "ddim", 2, "ahead", "61.9 vs 13.5"),
    Claim("(c) Euclidean CFM matches CFM on SO(3)", "cfm", "cfm_so3", "default", "equal", "67.8 vs 67.4"),
)
# Two methods "match" when the 95 % interval of their mean paired difference lies within this
# many points: the paper's pairs differ by 0.2 and 0.4, but a 2-core CPU's 3 seeds x 50
# episodes resolve about +-10 points.
EQUAL_MARGIN = 10.0
# Two-sided 95 % quantiles of Student's t by degrees of freedom (1 to 30; above: the normal's).
_T975 = (12.71, 4.30, 3.18, 2.78, 2.57, 2.45, 2.36, 2.31, 2.26, 2.23, 2.20, 2.18, 2.16, 2.14,
         2.13, 2.12, 2.11, 2.10, 2.09, 2.09, 2.08, 2.07, 2.07, 2.06, 2.06, 2.06, 2.05, 2.05, 2.05,
         2.04)  # fmt: skip


def method_of(objective: str, prediction: str) -> str | None:
    """The benchmark method that runs ``objective`` predicting ``prediction`` (not a variant of
    it with flags of its own, such as ``pfm_ddim_gripper1``)."""
    for name, m in METHODS.items():
        if m.objective == objective and m.prediction == prediction and not m.policy_flags:
            return name
    return None


def claim_value(entry: dict, k: int | str) -> float | None:
    return main_value(entry) if k == "default" else k_value(entry, k, "success")


def paired_difference(
    results: dict, tasks: list[str], a: str, b: str, k: int | str
) -> tuple[float, float, float, int] | None:
    """Mean of success(a) - success(b) over the (task, seed) runs on ``tasks`` both have at ``k``,
    with its 95 % interval (Student's t over those pairs) and their number; None without two pairs."""
    diffs = []
    for task in tasks:
        runs = results["runs"].get(task, {})
        for seed, entry in runs.get(a, {}).items():
            va, vb = claim_value(entry, k), claim_value(runs.get(b, {}).get(seed, {}), k)
            if va is not None and vb is not None:
                diffs.append(va - vb)
    if len(diffs) < 2:
        return None
    mean = statistics.fmean(diffs)
    half = (_T975[len(diffs) - 2] if len(diffs) - 1 <= len(_T975) else 1.96) * statistics.stdev(diffs)
    half /= math.sqrt(len(diffs))
    return mean, mean - half, mean + half, len(diffs)


def verdict(relation: str, low: float, high: float, both_at_chance: bool = False) -> str:
    """What the interval of a - b says of an "equal" or an "ahead" claim; nothing where both
    methods' success lies near the chance level (two failing policies "match" trivially)."""
    if both_at_chance:
        return f"says nothing: both within {EQUAL_MARGIN:g} points of chance"
    if relation == "equal":
        if -EQUAL_MARGIN <= low and high <= EQUAL_MARGIN:
            return f"holds (within {EQUAL_MARGIN:g} points)"
        if low > 0 or high < 0:
            return "does not hold: " + ("the first ahead" if low > 0 else "the second ahead")
        return "undecided (the interval spans 0 and a 10-point gap)"
    if low > 0:
        return "holds"
    if high < 0:
        return "does not hold: the second ahead"
    return "not shown (no difference beyond the noise)"


def claims_section(results: dict, tasks: list[str], ks: list[int]) -> list[str]:
    """``## The paper's claims``: each claim under the paper's parametrization (CFM and CFM on
    SO(3) predict the velocity, DDIM the noise) and with both predicting the clean chunk, from
    the runs on ``tasks`` that have both methods, at the ``ks`` swept; empty when no claim has two
    pairs of runs."""
    chance = across_tasks(results, "random_actions", tasks, main_value)
    rows = []
    for claim in PAPER_CLAIMS:
        k = max(ks) if claim.k == "most" and ks else claim.k
        if k == "most" or (k != "default" and k not in ks):
            continue
        for index, name in ((0, "paper's"), (1, "clean chunk")):
            if claim.a not in PARAMETRIZATIONS or claim.b not in PARAMETRIZATIONS:
                continue
            a = method_of(claim.a, PARAMETRIZATIONS[claim.a][index])
            b = method_of(claim.b, PARAMETRIZATIONS[claim.b][index])
            diff = paired_difference(results, tasks, a, b, k) if a and b else None
            if diff is None:
                continue
            mean, low, high, n = diff
            stats = [across_tasks(results, m, tasks, lambda e, m_k=k: claim_value(e, m_k)) for m in (a, b)]
            at_chance = bool(chance) and all(s and s[0] <= chance[0] + EQUAL_MARGIN for s in stats)
            values = [cell(s) for s in stats]
            k_shown = "preset" if k == "default" else f"{k}" + (" (largest run)" if claim.k == "most" else "")
            rows.append(
                f"| {claim.label} (paper: {claim.paper}) | {name}: {short_label(a)} vs {short_label(b)} "
                f"| {k_shown} | {values[0]} | {values[1]} | {mean:+.1f} ({low:+.1f} to {high:+.1f}, {n}) "
                f"| {verdict(claim.relation, low, high, at_chance)} |"
            )
    if not rows:
        return []
    return [
        "## The paper's claims",
        "",
        "Each claim of the paper's ablations, under its parametrization (CFM and CFM on SO(3) predict the "
        "velocity, DDIM the noise) and with both methods predicting the clean chunk, on the same demos, "
        "trainings and evaluation episodes. Success is the mean over tasks per seed, then mean ± std "
        "over seeds; the difference is the mean over the (task, seed) runs both methods have, with its "
        f'95 % interval (Student\'s t) and their number. "Matches" holds when that interval lies within '
        f'±{EQUAL_MARGIN:g} points; "far ahead" when it lies above 0; a claim says nothing where both '
        f"methods' success lies within {EQUAL_MARGIN:g} points of chance."
        + (f" Chance level (random actions): {cell(chance)} %." if chance else ""),
        "",
        "| claim | parametrization | k | first (%) | second (%) | first − second (95 % interval, runs) "
        "| here |",
        "|---|---|---|---:|---:|---|---|",
        *rows,
        "",
    ]
