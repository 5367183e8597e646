"""``pfm-benchmark``'s report: a results dict to ``docs/RESULTS.md`` (markdown) and its two plots.

The results dict is what :class:`~lerobot_pointflowmatch.scripts.benchmark.Benchmark` saves
as ``results.json``: the settings, the machine, every run's success and latency, the
commands. The table follows the paper's (methods x tasks, mean and spread over training
seeds), with the paper's numbers beside ours for reference.
"""

from __future__ import annotations

import math
import shlex
import statistics
from dataclasses import dataclass
from pathlib import Path

from lerobot_pointflowmatch.benchmarking.budgets import BUDGETS, METHODS, PARAMETRIZATIONS
from lerobot_pointflowmatch.envs.metaworld.defaults import EPISODE_STEPS

# The paper (Chisari et al., CoRL 2024): RLBench, 8 tasks, 100 episodes x 3 seeds, k = 50.
# A different benchmark (other tasks, simulator, demos and budget): for reference only.
# The paper's numbers belong to its parametrizations: CFM and CFM on SO(3) predict the velocity,
# DDIM the noise.
PAPER_MEAN = {
    "pfm_cfm_velocity": 67.8,
    "pfm_ddim": 68.0,
    "pfm_cfm_so3_velocity": 67.4,
    "diffusion_images": 18.7,
}
PAPER_KS = (1, 2, 4, 8, 16, 50)
PAPER_K = {
    "pfm_cfm_velocity": {
        "success": (36.8, 61.9, 66.0, 68.8, 69.3, 67.8),
        "latency_ms": (29, 49, 85, 149, 189, 354),
    },
    "pfm_ddim": {"success": (19.4, 13.5, 66.3, 66.9, 66.3, 68.0), "latency_ms": (30, 50, 89, 149, 190, 362)},
}


def short_label(method: str) -> str:
    """A method's label without its input ("CFM / velocity") for the k-sweep rows and lines."""
    return METHODS[method].short_label or METHODS[method].label


def mean_std(values: list[float]) -> tuple[float, float, int] | None:
    values = [v for v in values if v is not None and not math.isnan(v)]
    if not values:
        return None
    return statistics.fmean(values), (statistics.stdev(values) if len(values) > 1 else 0.0), len(values)


def cell(stats: tuple[float, float, int] | None, digits: int = 1) -> str:
    if stats is None:
        return "–"
    mean, std, n = stats
    return f"{mean:.{digits}f} ± {std:.{digits}f}" if n > 1 else f"{mean:.{digits}f}"


def number(value: float | None, digits: int) -> str:
    return "–" if value is None or math.isnan(value) else f"{value:.{digits}f}"


def success_stats(results: dict, task: str, method: str) -> tuple[float, float, int] | None:
    seeds = results["runs"].get(task, {}).get(method, {})
    return mean_std([r["main"]["success"] for r in seeds.values() if "main" in r])


def seeds_with_result(results: dict, tasks: list[str], method: str) -> str:
    """How many training seeds with a final result ``method`` has per task of ``tasks``: "3", or
    "1 to 3" where the tasks differ."""
    counts = [(success_stats(results, t, method) or (0, 0, 0))[2] for t in tasks]
    return f"{min(counts)}" if min(counts) == max(counts) else f"{min(counts)} to {max(counts)}"


def across_tasks(results: dict, method: str, tasks: list[str], value) -> tuple[float, float, int] | None:
    """Per training seed, the mean over tasks of ``value(entry)``; then mean and std over seeds.

    A seed counts only when every task has the value (else the mean mixes tasks)."""
    per_seed = []
    for seed in results["settings"]["seeds"]:
        values = [value(results["runs"].get(t, {}).get(method, {}).get(str(seed), {})) for t in tasks]
        if values and all(v is not None for v in values):
            per_seed.append(statistics.fmean(values))
    return mean_std(per_seed)


def best5_value(entry: dict):
    """DP3's statistic of one training: the mean of the 5 best periodic evaluations (of all,
    when there are fewer; None without any)."""
    values = sorted((r["success"] for r in entry.get("periodic", {}).values()), reverse=True)
    return statistics.fmean(values[:5]) if values else None


def best5_stats(results: dict, task: str, method: str) -> tuple[float, float, int] | None:
    seeds = results["runs"].get(task, {}).get(method, {})
    return mean_std([best5_value(r) for r in seeds.values()])


DP3_PUBLISHED, IMAGE_DP_PUBLISHED = 1, 2  # their columns in envs.metaworld.tasks.PUBLISHED


def published(tasks: list[str], column: int) -> tuple[list[tuple[float, float] | None], float | None]:
    """A published row of DP3's appendix table (``column``: DP3_PUBLISHED or IMAGE_DP_PUBLISHED):
    per task (mean, std) or None where it has none, and the mean over ``tasks`` if all have one."""
    from lerobot_pointflowmatch.envs.metaworld.tasks import PUBLISHED

    values = [PUBLISHED[t][column] if t in PUBLISHED else None for t in tasks]
    known = [v[0] for v in values if v]
    return values, statistics.fmean(known) if known and len(known) == len(tasks) else None


def metaworld_rows(results: dict, tasks: list[str], methods: list[str]) -> list[str]:
    """The success table's extra Meta-World rows: DP3's statistic of our PointFlowMatch trainings,
    and DP3's and image Diffusion Policy's published numbers (DP3's appendix table)."""
    rows = []
    for m in methods:
        if any(best5_stats(results, t, m) for t in tasks):
            row = [cell(best5_stats(results, t, m)) for t in tasks]
            row.append(cell(across_tasks(results, m, tasks, best5_value)))
            rows.append(
                f"| {METHODS[m].label}, DP3's statistic (mean of the 5 best periodic evaluations) | "
                + " | ".join(row)
                + " |"
            )
    for name, column in (
        ("DP3 (published, DP3's statistic)", DP3_PUBLISHED),
        ("Diffusion Policy, image (published, DP3's table)", IMAGE_DP_PUBLISHED),
    ):
        values, mean = published(tasks, column)
        row = [f"{v[0]:g} ± {v[1]:g}" if v else "–" for v in values]
        row.append(f"{mean:.1f}" if mean is not None else "–")
        rows.append(f"| {name} | " + " | ".join(row) + " |")
    return rows


def main_value(entry: dict, key: str = "success"):
    return entry.get("main", {}).get(key)


def k_value(entry: dict, k: int, key: str):
    return entry.get("k", {}).get(str(k), {}).get(key)


# ----------------------------------------------------------------------------- the paper's claims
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


def k_per_task_lines(results: dict, tasks: list[str], methods: list[str], ks: list[int]) -> list[str]:
    """Per task and k-swept method: success (%) at each k, mean ± std over the seeds that ran it,
    beside the preset k's; the rows with no k evaluated are left out (a partial study shows
    what it has; the means above need every task)."""
    lines = [
        "| task | method | " + " | ".join(f"k = {k}" for k in ks) + " | preset k | seeds |",
        "|---|---|" + "---:|" * (len(ks) + 2),
    ]
    for t in tasks:
        for m in methods:
            entries = list(results["runs"].get(t, {}).get(m, {}).values())
            at_k = [mean_std([k_value(e, k, "success") for e in entries]) for k in ks]
            if not any(at_k):
                continue
            preset = success_stats(results, t, m)
            seeds = sum(1 for e in entries if e.get("k"))
            row = [cell(c) for c in (*at_k, preset)]
            lines.append(f"| `{t}` | {short_label(m)} | " + " | ".join(row) + f" | {seeds} |")
    return lines if len(lines) > 2 else []


def table_methods(results: dict, tasks: list[str]) -> list[str]:
    """The settings' methods, then any other method with runs on these tasks (a run directory
    can hold more than one invocation's: Meta-World's methods study adds methods on 4 tasks)."""
    listed = [m for m in results["settings"]["methods"] if m in METHODS]
    ran = {m for t in tasks for m in results["runs"].get(t, {}) if results["runs"][t][m]}
    return listed + [m for m in METHODS if m in ran and m not in listed]


def swept_ks(results: dict, tasks: list[str]) -> list[int]:
    """The settings' k sweep and every k some run on these tasks was evaluated at."""
    ks = {int(k) for k in results["settings"]["ks"]}
    for t in tasks:
        for seeds in results["runs"].get(t, {}).values():
            ks |= {int(k) for entry in seeds.values() for k in entry.get("k", {})}
    return sorted(ks)


def k_sweep_text(ks: list[int], own_ks: list[int]) -> str:
    """The budget table's k sweep: every k the report shows (:func:`swept_ks`), and, where some
    are not in this invocation's ``own_ks`` (its settings'), that those come from runs another
    invocation made into the same record (the 12-task table shows the methods study's sweep of
    its trainings)."""
    if not ks:
        return "none"
    text = ", ".join(map(str, ks)) + " (CFM and DDIM)"
    if set(ks) - set(own_ks):
        own = ", ".join(map(str, own_ks)) if own_ks else "none"
        text += f"; this run's own: {own}, the others from runs of other invocations in this record"
    return text


def compared_tasks(results: dict, tasks: list[str], methods: list[str]) -> list[str]:
    """The tasks on which every trained method has a result (its means compare like with like)."""
    trained = [m for m in methods if not METHODS[m].rollout]
    return [t for t in tasks if all(success_stats(results, t, m) for m in trained)]


def k_sweep_view(results: dict, tasks: list[str], methods: list[str]) -> tuple[list[str], list[str]]:
    """The k-swept methods (PointFlowMatch's) and the tasks all of them ran, which the k sweep,
    its plot and the claims read: a baseline that ran on fewer tasks (the image diffusion) does
    not narrow them; all ``tasks`` where none has every one of those methods."""
    k_methods = [m for m in methods if METHODS[m].k_sweep]
    return k_methods, compared_tasks(results, tasks, k_methods) or tasks


def k_tasks_text(k_tasks: list[str], compared: list[str]) -> str:
    """The sentence that says which tasks the k sweep and the claims read: the same as the
    table's, or more (every PointFlowMatch method ran there, a baseline did not)."""
    if k_tasks == compared:
        return " The k sweep and the paper's claims below are over these tasks too."
    return (
        f" The k sweep and the paper's claims below compare PointFlowMatch's methods only and are over "
        f"the {len(k_tasks)} tasks all of those ran."
    )


def target_lines(results: dict, tasks: list[str], methods: list[str]) -> list[str]:
    """Meta-World: where the first PointFlowMatch method stands against DP3's published success,
    by DP3's statistic (the like-with-like one): on how many tasks at or above, the mean, and by
    how much each short task falls short; with the target when ``tasks`` are the 12 of the
    benchmark (at or above on at least 8 and on the mean)."""
    from lerobot_pointflowmatch.envs.metaworld.tasks import BENCHMARK_TASKS

    trained = [m for m in methods if METHODS[m].policy_type == "pointflowmatch"]
    if not trained:
        return []
    method = trained[0]
    values, dp3_mean = published(tasks, DP3_PUBLISHED)
    ours = [best5_stats(results, t, method) for t in tasks]
    pairs = [(t, o[0], v[0]) for t, o, v in zip(tasks, ours, values, strict=True) if o and v]
    if not pairs:
        return []
    at_or_above = sum(o >= p for _, o, p in pairs)
    mean = across_tasks(results, method, tasks, best5_value)
    short = ", ".join(f"`{t}` {o - p:+.1f}" for t, o, p in pairs if o < p)
    target = (
        "the target: at or above on at least 8 of the 12 tasks and on their mean; "
        if list(tasks) == list(BENCHMARK_TASKS)
        else ""
    )
    mean_text = (
        f"its mean {mean[0]:.1f} against DP3's {dp3_mean:.1f}"
        if mean and dp3_mean is not None
        else "no mean yet (a training seed must have every task)"
    )
    return [
        f"Against DP3's published success ({target}by DP3's statistic of {METHODS[method].label}): at or "
        f"above on {at_or_above} of the {len(pairs)} tasks with a result, {mean_text}."
        + (f" Short by (points): {short}." if short else ""),
    ]


def other_budgets_section(results: dict, tasks: list[str], others: list[dict], metaworld: bool) -> list[str]:
    """``## Other budgets``: the trained methods of other records of the suite (``--compare-with``)
    on the same tasks, beside this report's; ``others``: {"path", "record", "differs"} each."""
    if not others:
        return []
    lines = [
        "## Other budgets",
        "",
        "What other budgets did on the same tasks and evaluation episodes (the records listed under the "
        "table), beside this report's own: mean ± standard deviation over each one's training seeds; a "
        "mean only where a seed has every task.",
        "",
        "| budget | method | " + " | ".join(f"`{t}`" for t in tasks) + " | mean |",
        "|---|---|" + "---:|" * (len(tasks) + 1),
    ]
    for record in (results, *(other["record"] for other in others)):
        budget = f"`{record['settings']['budget']}`" + (" (this report)" if record is results else "")
        for m in (m for m in table_methods(record, tasks) if not METHODS[m].rollout):
            rows = [("final checkpoint" if metaworld else "", success_stats, main_value)]
            if metaworld:
                rows.append(("DP3's statistic", best5_stats, best5_value))
            for kind, per_task, value in rows:
                cells = [cell(per_task(record, t, m)) for t in tasks]
                if all(c == "–" for c in cells):
                    continue
                cells.append(cell(across_tasks(record, m, tasks, value)))
                name = short_label(m) + (f", {kind}" if kind else "")
                lines.append(f"| {budget} | {name} | " + " | ".join(cells) + " |")
    if metaworld:
        values, mean = published(tasks, DP3_PUBLISHED)
        lines.append(
            "| DP3 (published) | DP3's statistic | "
            + " | ".join(f"{v[0]:g}" if v else "–" for v in values)
            + f" | {number(mean, 1)} |"
        )
    lines.append("")
    for other in others:
        record = other["record"]
        budget = record["settings"]["budget"]
        trained = [m for m in table_methods(record, tasks) if not METHODS[m].rollout]
        seeds = ", ".join(f"{m} {seeds_with_result(record, tasks, m)}" for m in trained)
        description = f": {BUDGETS[budget].description}" if budget in BUDGETS else ""
        differs = f" Against this report's budget: {other['differs']}." if other.get("differs") else ""
        lines.append(
            f"- `{budget}` (record `{other['path']}`; training seeds with a result per task: {seeds})"
            f"{description}.{differs}"
        )
    return lines + [""]


def success_table(results: dict, tasks: list[str], methods: list[str], metaworld: bool) -> list[str]:
    """The success table: a row per method over ``tasks`` and their mean (Panda: the paper's mean
    beside it; Meta-World: DP3's statistic and the published rows under it)."""
    lines = [
        "| method | "
        + " | ".join(f"`{t}`" for t in tasks)
        + " | mean |"
        + ("" if metaworld else " paper (RLBench, 8 tasks) |"),
        "|---|" + "---:|" * (len(tasks) + (1 if metaworld else 2)),
    ]
    for m in methods:
        row = [cell(success_stats(results, t, m)) for t in tasks]
        row.append(cell(across_tasks(results, m, tasks, main_value)))
        paper = PAPER_MEAN.get(m)
        tail = "" if metaworld else f" {paper if paper else '–'} |"
        lines.append(
            f"| {METHODS[m].label}, final checkpoint | "
            if metaworld and not METHODS[m].rollout
            else f"| {METHODS[m].label} | "
        )
        lines[-1] += " | ".join(row) + " |" + tail
    if metaworld:
        lines += metaworld_rows(results, tasks, methods)
    return lines


def episode_limit(episode_length: int | None, metaworld: bool) -> str:
    """How long an evaluation episode may last, in the suite's units."""
    if metaworld:  # env steps of 4-D actions; an episode ends at its first success (DP3's rule)
        return f"at most {episode_length or EPISODE_STEPS} steps, success at the first successful one"
    return f"time limit {episode_length or 'the task default'} ticks"


def render_markdown(
    results: dict,
    png_names: tuple[str, str] = ("results_success.png", "results_k.png"),
    other_records: list[dict] = (),
) -> str:
    """The report; ``results`` as :class:`Benchmark` writes it (settings, machine, runs, commands);
    ``other_records``: other records of the suite to set beside it (see :func:`other_budgets_section`)."""
    s, machine = results["settings"], results["machine"]
    tasks = s["tasks"]
    methods, ks = table_methods(results, tasks), swept_ks(results, tasks)
    compared = compared_tasks(results, tasks, methods) or tasks  # the means' tasks
    k_methods, k_tasks = k_sweep_view(results, tasks, methods)
    metaworld = s.get("suite", "panda") == "metaworld"
    lines = ["# Results: Meta-World" if metaworld else "# Results", ""]
    if s["budget"].endswith("ci"):
        lines += [
            "> **CI-budget smoke run.** A few training steps and two short evaluation episodes: this "
            "checks that the pipeline runs end to end; the success rates below say nothing about the "
            "methods. Regenerate with a real budget (see [Commands](#commands)).",
            "",
        ]
    if results.get("note"):
        lines += [f"> {results['note']}", ""]
    default_cameras = "corner2 (DP3's camera)" if metaworld else "the four default cameras"
    lines += [
        f"Generated by `{results['invocation']}` on {results['date']} "
        f"({results.get('total_minutes', math.nan):.1f} min; its CLIs, re-used runs included, took "
        f"{results.get('cli_minutes', math.nan):.0f} min). Every method trains on the same demos with "
        "the same budget and is evaluated on the same episodes, whose seeds the demos never used.",
        "",
        "## Machine",
        "",
        "| | |",
        "|---|---|",
        f"| CPU | {machine['cpu']} ({machine['cores']} cores) |",
        f"| GPU | {machine['gpu'] or 'none'} (device `{machine['device']}`) |",
        "| software | "
        + (
            machine.get("software")
            or f"python {machine['python']}, torch {machine['torch']}, lerobot {machine['lerobot']}"
        )
        + " |",
        f"| platform | {machine['platform']} |",
        f"| commit | {machine.get('commit') or '?'} (this report) |",
        *(
            [f"| trainings made at | {', '.join(f'{c} ({n})' for c, n in results['run_commits'].items())} |"]
            if results.get("run_commits")
            else []
        ),
        *(  # one run directory can span venvs: which simulator made which numbers
            f"| {what} made with | {', '.join(f'{v} ({n})' for v, n in counts.items())} |"
            for what, counts in results.get("run_software", {}).items()
            if counts
        ),
        "",
        "## Budget",
        "",
        f"Preset `{s['budget']}`{': ' + BUDGETS[s['budget']].description if s['budget'] in BUDGETS else ''}.",
        "",
        "| | |",
        "|---|---|",
        f"| tasks | {', '.join(f'`{t}`' for t in tasks)} |",
        f"| demos per task | {s['num_episodes']} scripted-expert episodes (`pfm-record`), the same for all |",
        f"| observations | {s['points']}-point clouds from "
        f"{'cameras ' + ', '.join(s['cameras']) if s['cameras'] else default_cameras}; "
        f"the `{s['image_camera']}` RGB image at {s['image_size']} x {s['image_size']} for the image one |",
        f"| training | {s['steps']} steps, batch {s['batch_size']}, per training seed "
        f"{', '.join(map(str, s['seeds']))} (`lerobot-train --seed`) |",
        f"| evaluation | {s['eval_episodes']} episodes per run (`lerobot-eval`, seeds {s['eval_seed']} + i), "
        f"{episode_limit(s['episode_length'], metaworld)} |",
        f"| k sweep | {k_sweep_text(ks, s['ks'])} |",
        *(
            [
                f"| periodic evaluations | {s['periodic_evals']} checkpoints of each "
                + (
                    f"training of {', '.join(f'`{m}`' for m in s['periodic_methods'])}"
                    if s.get("periodic_methods") is not None
                    else "PointFlowMatch training"
                )
                + " "
                f"(every {s['steps'] // s['periodic_evals']} steps), {s['periodic_episodes']} episodes each "
                "(for DP3's statistic) |"
            ]
            if s.get("periodic_evals")
            else []
        ),
        *(
            [f"| trainings | the demos and checkpoints of `{s['trainings_from']}`, evaluated anew |"]
            if s.get("trainings_from")
            else []
        ),
        f"| PointFlowMatch flags | {' '.join(f'`{f}`' for f in s['pfm_flags']) or 'the CPU preset'} |",
        f"| diffusion flags | {' '.join(f'`{f}`' for f in s['diffusion_flags']) or 'LeRobot defaults'} |",
        "",
        "## Success rate (%)",
        "",
        "Mean ± standard deviation over training seeds (n = number of seeds with a result); the mean "
        "column averages the tasks per seed first. Each method at its default inference steps "
        "(PointFlowMatch's preset k, LeRobot diffusion's 100 DDPM steps).",
        "",
        *success_table(results, tasks, methods, metaworld),
    ]
    lines += [
        "",
        "Training seeds with a final result, per task (fewest to most where the tasks differ): "
        + ", ".join(f"{m} {seeds_with_result(results, tasks, m)}" for m in methods)
        + ".",
        *(
            [*METAWORLD_NOTES, *target_lines(results, tasks, methods)]
            if metaworld
            else [
                "The paper's column is the mean over its 8 RLBench tasks (100 episodes x 3 seeds, k = 50, "
                "far larger training budget): **a different benchmark**, for reference only, not comparable "
                "cell by cell."
            ]
        ),
        "",
        f"![success per task]({png_names[0]})",
        "",
        *other_budgets_section(results, tasks, list(other_records), metaworld),
    ]
    if len(compared) < len(tasks):
        lines += [
            f"## Every method on the same {len(compared)} tasks",
            "",
            "Some methods ran on only some of the tasks (their mean above is left out); here every "
            f"method on the {len(compared)} tasks all of them ran, with means over those."
            + (k_tasks_text(k_tasks, compared) if ks else ""),
            "",
            *success_table(results, compared, methods, metaworld),
            "",
        ]
    if k_methods and ks:
        lines += [
            "## Inference steps k",
            "",
            "Success (%) and latency (ms per policy call) against k, mean over the tasks per seed, then "
            "mean ± std over seeds"
            + (f" (the tasks: {', '.join(f'`{t}`' for t in k_tasks)})" if len(k_tasks) < len(tasks) else "")
            + ". Latency: median of repeated calls on one fixed observation (see "
            "Notes); the paper's times are as printed there (hardware not stated).",
            "",
            "| | " + " | ".join(f"k = {k}" for k in ks) + " |",
            "|---|" + "---:|" * len(ks),
        ]
        for m in k_methods:
            name = short_label(m)
            for key, unit, digits in (("success", "success (%)", 1), ("latency_ms", "latency (ms)", 1)):
                ours = [
                    cell(
                        across_tasks(results, m, k_tasks, lambda e, k=k, key=key: k_value(e, k, key)), digits
                    )
                    for k in ks
                ]
                lines.append(f"| {name} {unit}, ours | " + " | ".join(ours) + " |")
                paper = PAPER_K.get(m, {}).get(key)
                if paper:
                    row = [str(paper[PAPER_KS.index(k)]) if k in PAPER_KS else "–" for k in ks]
                    lines.append(f"| {name} {unit}, paper | " + " | ".join(row) + " |")
        lines += [
            "",
            "The paper (k = 50 too): CFM 67.8 % in 354 ms, DDIM 68.0 % in 362 ms.",
            "",
            f"![success and latency against k]({png_names[1]})",
            "",
        ]
        per_task = k_per_task_lines(results, tasks, k_methods, ks)
        if per_task:
            lines += [
                "<details><summary>Success (%) against k per task</summary>",
                "",
                "Mean ± std over the seeds with a k sweep (`seeds`), each task on its own, so a partial "
                "study shows what ran; the preset k's column is over every seed with a final result.",
                "",
                *per_task,
                "",
                "</details>",
                "",
            ]
    lines += claims_section(results, k_tasks, ks)
    lines += ["## Per run", "", "<details><summary>Every evaluation</summary>", ""]
    lines += [
        "| task | method | seed | k | success (%) | episodes | latency (ms) | train (s) | eval (s) |",
        "|---|---|---:|---|---:|---:|---:|---:|---:|",
    ]
    for t in tasks:
        for m in methods:
            for seed, entry in sorted(results["runs"].get(t, {}).get(m, {}).items(), key=lambda x: int(x[0])):
                evals = [("default", entry["main"])] if "main" in entry else []
                evals += sorted(entry.get("k", {}).items(), key=lambda x: int(x[0]))
                periodic = sorted(entry.get("periodic", {}).items(), key=lambda x: int(x[0]))
                evals += [(f"default, checkpoint of step {at}", r) for at, r in periodic]
                for k, r in evals:
                    k_shown = f"default ({r.get('num_inference_steps')})" if k == "default" else k
                    lines.append(
                        f"| {t} | {m} | {seed} | {k_shown} | {r['success']:.0f} | {r['n_episodes']} | "
                        f"{number(r.get('latency_ms'), 1)} | {number(entry.get('train_seconds'), 0)} | "
                        f"{number(r.get('eval_seconds'), 0)} |"
                    )
    lines += ["", "</details>", ""]
    if results.get("failures"):
        lines += ["## Failures", ""] + [f"- {f}" for f in results["failures"]] + [""]
    if results.get("missing"):
        lines += [
            "## Not run yet",
            "",
            f"{len(results['missing'])} run(s) of this budget had not finished when the report was written "
            "(`--report-only`); their cells are missing above. `--resume` runs them:",
            "",
        ]
        lines += [f"- `{m}`" for m in results["missing"]] + [""]
    if results.get("skipped"):
        lines += ["## Skipped", ""] + [f"- {f}" for f in results["skipped"]] + [""]
    if results.get("replaced"):
        lines += replaced_section(results["replaced"])
    lines += [
        "## Notes",
        "",
        "- Latency is measured by `pfm-benchmark` itself, not by lerobot-eval: the checkpoint is loaded "
        "in-process, the first observation of evaluation episode 0 is converted as lerobot-eval converts "
        "it, and one call is `policy.reset()` + pre-processor + `select_action` + post-processor, so the "
        "queue is empty and the whole chunk is predicted (encoding plus k integration or denoising "
        f"steps); median of the budget's repeats after a warm-up, {s['threads']} torch thread(s). "
        "Both PointFlowMatch and LeRobot's diffusion then execute `n_action_steps` actions from that "
        "chunk before the next prediction (see the per-run table).",
        "- A run's success is lerobot-eval's `pc_success` from its `eval_info.json`.",
        "- Chance level (`random_actions`): the same evaluation episodes driven by a new random action "
        + (
            "every step (uniform in Meta-World's action box [-1, 1]^4"
            if metaworld
            else "every tick (xyz uniform in the box the demos' actions span, a uniformly random rotation, a "
            "random gripper opening"
        )
        + "; its seed is the training seed's), counted by the task's own success "
        "rule. A method is only as good as its margin over this row.",
        "- Expert (`expert`): the scripted expert that recorded the demos, on the same evaluation "
        "episodes (seeds the demos never used).",
        "",
        "## Commands",
        "",
        "Regenerate this file (add `--resume --output-dir <dir>` to continue an interrupted run):",
        "",
        "```bash",
        results["invocation"],
        "```",
        "",
        *(
            [
                f"Or write it again from the record of its runs (`{results['results_json']}`: every result "
                "and the command that made it), running nothing:",
                "",
                "```bash",
                f"{results['invocation']} --resume --report-only --results-json {results['results_json']}"
                # Without the run's folder the "Not run yet" paths would name a new timestamped one.
                + (f" --output-dir {shlex.quote(results['output_dir'])}" if results.get("output_dir") else "")
                # --report-only writes no record: its --note lives on only in this command.
                + (f" --note {shlex.quote(results['note'])}" if results.get("note") else ""),
                "```",
                "",
            ]
            if results.get("results_json")
            else []
        ),
        f"<details><summary>Every command it ran ({len(results.get('commands', []))})</summary>",
        "",
        "```bash",
        *results.get("commands", []),
        "```",
        "",
        "</details>",
        "",
    ]
    return "\n".join(lines)


# What the Meta-World table's reader must know to compare with DP3's published numbers.
METAWORLD_NOTES = [
    "Final checkpoint: the success of the checkpoint at the end of training on the evaluation episodes. "
    "DP3's statistic: DP3 reports, per seed, the mean of the 5 highest success rates among its "
    "periodic evaluations during training (20 episodes every 200 epochs); the row so named computes "
    "the same from our periodic evaluations (the budget's `periodic_evals` checkpoints, "
    "`periodic_episodes` episodes each), so it is the one to hold against the published rows. It "
    "picks the best of several noisy evaluations and so reads higher than a final checkpoint.",
    "Published rows: DP3's appendix table (Ze et al., *3D Diffusion Policy*, RSS 2024), 3 seeds. "
    "They were run with DP3's code and the Meta-World fork it bundles (v2 tasks, on mujoco-py "
    "2.1.2 and MuJoCo 2.1, per its INSTALL.md), 3000 epochs at batch 128 on a GPU; ours runs "
    "Meta-World 3.0.0's v3 tasks on MuJoCo 4 with the budget above on this machine. Same "
    "protocol otherwise: 10 scripted demos, corner2 depth to 512 farthest-point-sampled points, "
    "horizon 4, 2 observations, 3 executed actions, 200-step episodes that succeed at their "
    "first successful step.",
]


def replaced_section(replaced: list[dict]) -> list[str]:
    """``## Replaced runs``: sub-runs trained again (checkpoint lost, or the method changed); their
    old results are in the record, never in the tables above."""
    lines = [
        "## Replaced runs",
        "",
        "Trained again; the tables above hold only the new training's results. The old ones stay in "
        "the record (`replaced`):",
        "",
    ]
    for old in replaced:
        entry = old.get("entry", {})
        main = entry.get("main", {}).get("success")
        shown = f"{main:.0f} % at the default k" if main is not None else "no final result"
        why = old.get("why") or "its checkpoint was gone with results missing"
        lines.append(f"- {old['task']} / {old['method']} / seed {old['seed']}: {shown}; {why}.")
    return lines + [""]


def plot(results: dict, success_png: Path, k_png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = results["settings"]
    tasks = s["tasks"]
    methods, ks = table_methods(results, tasks), swept_ks(results, tasks)
    k_methods, k_tasks = k_sweep_view(results, tasks, methods)
    metaworld = s.get("suite", "panda") == "metaworld"
    groups = [*tasks, "mean"]
    fig, ax = plt.subplots(figsize=(max(6.0, 1.8 + 1.6 * len(groups)), 4.4))
    width = 0.8 / max(1, len(methods))
    for i, m in enumerate(methods):
        stats = [success_stats(results, t, m) for t in tasks] + [across_tasks(results, m, tasks, main_value)]
        xs = [g + (i - (len(methods) - 1) / 2) * width for g in range(len(groups))]
        ran = [(x, st) for x, st in zip(xs, stats, strict=True) if st]  # no bar where it has not run
        ax.bar(
            [x for x, _ in ran], [st[0] for _, st in ran], width,
            yerr=[st[1] for _, st in ran], capsize=3, label=METHODS[m].label,
        )  # fmt: skip
        if m in PAPER_MEAN and not metaworld:
            paper_label = "paper (RLBench mean, another benchmark)" if i == 0 else None
            ax.plot(xs[-1], PAPER_MEAN[m], "k_", markersize=12, markeredgewidth=2, label=paper_label)
    if metaworld:  # the published numbers to hold our DP3 statistic against
        values, mean = published(tasks, DP3_PUBLISHED)
        marks = [(g, v[0]) for g, v in enumerate(values) if v]
        if mean is not None:
            marks.append((len(tasks), mean))  # the "mean" group
        ax.plot(
            [g for g, _ in marks], [v for _, v in marks], "k_", markersize=40, markeredgewidth=2,
            label="DP3 (published, DP3's statistic)",
        )  # fmt: skip
    ax.set_xticks(range(len(groups)), groups)
    ax.set_ylabel("success (%)")
    ax.set_ylim(0, 105)
    checkpoint = "final checkpoints, " if metaworld else ""
    ax.set_title(f"success over training seeds ({checkpoint}budget {s['budget']})")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2)
    fig.tight_layout()
    fig.savefig(success_png, dpi=120, bbox_inches="tight")
    plt.close(fig)

    fig, (ax_s, ax_t) = plt.subplots(1, 2, figsize=(9, 3.6))
    for m in k_methods:
        name = short_label(m)
        for ax, key in ((ax_s, "success"), (ax_t, "latency_ms")):
            stats = [
                across_tasks(results, m, k_tasks, lambda e, k=k, key=key: k_value(e, k, key)) for k in ks
            ]
            pts = [(k, st) for k, st in zip(ks, stats, strict=True) if st]
            if pts:
                line = ax.errorbar(
                    [k for k, _ in pts], [st[0] for _, st in pts], yerr=[st[1] for _, st in pts],
                    marker="o", capsize=3, label=f"{name} (ours)",
                )  # fmt: skip
                color = line[0].get_color()
            else:
                color = None
            paper = PAPER_K.get(m, {}).get(key)
            if paper:
                ax.plot(PAPER_KS, paper, "--", marker="x", color=color, alpha=0.6, label=f"{name} (paper)")
    ticks = sorted({*ks, *PAPER_KS})
    for ax, label in ((ax_s, "success (%)"), (ax_t, "latency per policy call (ms)")):
        ax.set_xscale("log", base=2)
        ax.set_xticks(ticks, [str(k) for k in ticks])
        ax.set_xlabel("inference steps k")
        ax.set_ylabel(label)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    ax_s.set_ylim(0, 105)
    ax_t.set_yscale("log")
    fig.suptitle(f"success and latency against k (budget {s['budget']}; paper: RLBench, other hardware)")
    fig.tight_layout()
    fig.savefig(k_png, dpi=120)
    plt.close(fig)


def write_report(results: dict, results_path: Path, other_records: list[dict] = ()) -> tuple[Path, Path]:
    """The report at ``results_path`` and its two plots beside it (``other_records``: see
    :func:`other_budgets_section`); returns the plots' paths."""
    results_path.parent.mkdir(parents=True, exist_ok=True)
    stem = results_path.stem.lower()
    success_png = results_path.with_name(f"{stem}_success.png")
    k_png = results_path.with_name(f"{stem}_k.png")
    plot(results, success_png, k_png)
    results_path.write_text(render_markdown(results, (success_png.name, k_png.name), other_records))
    return success_png, k_png
