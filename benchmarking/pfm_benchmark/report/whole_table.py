"""The Meta-World report's success section for a run beyond DP3's 12 tasks (up to the whole MT50
table): a row per task, grouped by DP3's difficulty groups, with DP3's and Diffusion Policy's
published numbers beside ours; the group means beside DP3's, Diffusion Policy's, MP1's and
FlowPolicy's; and where the run stands against its targets. The published numbers are
``data/metaworld_published.json`` (its README says where each comes from).

Every number is read from the record as it is, so a run in progress gives a report of what has
finished: each row says how many training seeds it has, and a group mean is given over complete
seeds (every task of the group) or, until one is, as the mean of the tasks that have a result,
marked so.
"""

from __future__ import annotations

import json
import statistics
from functools import cache
from pathlib import Path

from lerobot_pointflowmatch.envs.metaworld.tasks import BENCHMARK_TASKS
from pfm_benchmark.budgets import METHODS
from pfm_benchmark.report.numbers import across_tasks, best5_value, cell, main_value, mean_std

PUBLISHED_PATH = Path(__file__).resolve().parents[1] / "data" / "metaworld_published.json"
GROUPS = ("easy", "medium", "hard", "very hard")
# The share of the tasks at or above DP3 that the 50-task target asks for.
TASK_SHARE_TARGET = 2 / 3


@cache
def published_table() -> dict:
    """``data/metaworld_published.json``."""
    return json.loads(PUBLISHED_PATH.read_text())


def is_whole_table(tasks: list[str]) -> bool:
    """Whether a Meta-World run's report lists its tasks as rows: more tasks than DP3's subset."""
    return len(tasks) > len(BENCHMARK_TASKS)


def groups_of(tasks: list[str]) -> dict[str, list[str]]:
    """{DP3's difficulty group: the tasks of ``tasks`` in it, in their order}."""
    dp3 = published_table()["dp3"]
    return {
        g: [t for t in tasks if dp3[t]["group"] == g]
        for g in GROUPS
        if any(dp3[t]["group"] == g for t in tasks)
    }


def reported_by_mp1(task: str) -> bool:
    """Whether ``task`` is among the 34 Meta-World tasks FlowPolicy and MP1 report."""
    return task not in published_table()["flowpolicy"]["tasks_not_included_vs_dp3_50"]


def task_value(results: dict, task: str, method: str, value) -> tuple[float, float, int] | None:
    """Mean ± std over the training seeds of ``value(entry)`` for one task."""
    seeds = results["runs"].get(task, {}).get(method, {})
    return mean_std([value(entry) for entry in seeds.values()])


def group_value(results: dict, method: str, tasks: list[str], value) -> tuple[str, float | None]:
    """A group's mean as a cell and as a number: over the seeds that have every task (mean ±
    std), else the mean of the task means that exist, marked with how many tasks it has; "–"
    without any."""
    complete = across_tasks(results, method, tasks, value)
    if complete is not None:
        return cell(complete) + (f" (n = {complete[2]})" if complete[2] > 1 else ""), complete[0]
    means = [s[0] for t in tasks if (s := task_value(results, t, method, value))]
    if not means:
        return "–", None
    mean = statistics.fmean(means)
    return f"*{mean:.1f}, {len(means)} of {len(tasks)} tasks*", None


def published_mean(tasks: list[str], column: str) -> float:
    dp3 = published_table()["dp3"]
    return statistics.fmean(dp3[t][column][0] for t in tasks)


def whole_table_lines(results: dict, tasks: list[str], method: str) -> list[str]:
    """The success section's body for ``method`` (a PointFlowMatch method of the run)."""
    dp3 = published_table()["dp3"]
    groups = groups_of(tasks)
    final, stat = main_value, best5_value
    lines = [
        f"{METHODS[method].label}, mean ± standard deviation over training seeds (n: seeds with a result). "
        "*final*: the checkpoint at the end of training, on the evaluation episodes; *DP3's statistic*: "
        "the mean of the 5 best periodic evaluations, as DP3 reports, the one to hold against DP3's "
        "column. *DP3*, *DP*: DP3's Table XVIII (DP3 and image Diffusion Policy, 3 seeds, Meta-World's "
        "v2 tasks). *expert*, *random*: the scripted expert and uniform random actions on the same "
        "evaluation episodes.",
        "",
        "| group | task | n | expert | random | final | DP3's statistic | DP3 | DP | DP3's statistic − DP3 |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    differences = []
    for group, members in groups.items():
        for task in members:
            ours_final, ours_stat = (
                task_value(results, task, method, final),
                task_value(results, task, method, stat),
            )
            expert = task_value(results, task, "expert", final)
            chance = task_value(results, task, "random_actions", final)
            published_dp3, published_dp = dp3[task]["dp3"], dp3[task]["diffusion_policy"]
            difference = ours_stat[0] - published_dp3[0] if ours_stat else None
            if difference is not None:
                differences.append((difference, task))
            n = ours_final[2] if ours_final else 0
            lines.append(
                f"| {group} | `{task}` | {n} | {cell(expert, 0)} | {cell(chance, 0)} | {cell(ours_final)} | "
                f"{cell(ours_stat)} | {published_dp3[0]:g} ± {published_dp3[1]:g} | "
                f"{published_dp[0]:g} ± {published_dp[1]:g} | "
                + ("–" if difference is None else f"{difference:+.1f}")
                + " |"
            )
    lines += ["", *group_lines(results, tasks, method, final, stat)]
    lines += ["", *target_lines(results, tasks, method, stat, differences)]
    return lines


def group_lines(results: dict, tasks: list[str], method: str, final, stat) -> list[str]:
    """The group means: ours (final and DP3's statistic) beside DP3's and DP's over the same
    tasks, and on the 34 tasks MP1 and FlowPolicy report, theirs beside ours."""
    table = published_table()
    groups = groups_of(tasks)
    mp1 = table["mp1"]["group_means"]["MP1"]
    flow = table["flowpolicy"]["group_means"]["FlowPolicy"]
    lines = [
        "Group means. Ours over complete seeds (every task of the group; n seeds), else in italics the "
        "mean of the tasks with a result so far. MP1 (AAAI 2026, from secondary summaries, unverified) "
        "and FlowPolicy (AAAI 2025) report 34 of the 50 tasks (21 easy, 4 medium, 4 hard, 5 very hard): "
        "their columns sit beside ours and DP3's on those 34.",
        "",
        "| group | tasks | final | DP3's statistic | DP3 | DP | tasks of the 34 | DP3's statistic on them "
        "| DP3 on them | MP1 | FlowPolicy |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    rows = [*groups.items(), ("all", list(tasks))]
    for group, members in rows:
        subset = [t for t in members if reported_by_mp1(t)]
        final_cell, _ = group_value(results, method, members, final)
        stat_cell, _ = group_value(results, method, members, stat)
        subset_cell, _ = group_value(results, method, subset, stat) if subset else ("–", None)
        theirs = (
            (f"{mp1[group][0]:g} ± {mp1[group][1]:g}", f"{flow[group][0]:g} ± {flow[group][1]:g}")
            if group in mp1 and len(subset) == table["mp1"]["split"][group]
            else ("–", "–")
        )
        dp3, dp = published_mean(members, "dp3"), published_mean(members, "diffusion_policy")
        dp3_subset = f"{published_mean(subset, 'dp3'):.1f}" if subset else "–"
        lines.append(
            f"| {group} | {len(members)} | {final_cell} | {stat_cell} | {dp3:.1f} | {dp:.1f} | "
            f"{len(subset)} | {subset_cell} | {dp3_subset} | {theirs[0]} | {theirs[1]} |"
        )
    return lines


def target_lines(
    results: dict, tasks: list[str], method: str, stat, differences: list[tuple[float, str]]
) -> list[str]:
    """Where the run stands against its targets, by DP3's statistic: the 50-task mean at or above
    DP3's 73.1, each group at or above DP3's, at or above DP3 on two thirds of the tasks; and the
    tasks that fall shortest."""
    groups = groups_of(tasks)
    _, mean = group_value(results, method, tasks, stat)
    mean_text = (
        f"{mean:.1f} against DP3's {published_mean(tasks, 'dp3'):.1f}"
        if mean is not None
        else f"not yet: {len(differences)} of the {len(tasks)} tasks have a result"
    )
    group_texts = []
    for group, members in groups.items():
        _, value = group_value(results, method, members, stat)
        dp3 = published_mean(members, "dp3")
        group_texts.append(
            f"{group} " + (f"{value:.1f} / {dp3:.1f}" if value is not None else f"– / {dp3:.1f}")
        )
    at_or_above = sum(d >= 0 for d, _ in differences)
    needed = int(-(-TASK_SHARE_TARGET * len(tasks) // 1))
    shortest = ", ".join(f"`{t}` {d:+.1f}" for d, t in sorted(differences)[:5] if d < 0)
    so_far = ""
    if mean is None and differences:
        done = [t for _, t in differences]
        ours = statistics.fmean(task_value(results, t, method, stat)[0] for t in done)
        so_far = (
            f" So far, on the {len(done)} tasks with a result: {ours:.1f} against DP3's "
            f"{published_mean(done, 'dp3'):.1f} on the same tasks."
        )
    return [
        f"Targets, by DP3's statistic: the mean over all {len(tasks)} tasks {mean_text} (target: at or "
        f"above); the groups, ours / DP3: {'; '.join(group_texts)} (target: each at or above); at or "
        f"above DP3 on {at_or_above} of the {len(differences)} tasks with a result (target: {needed} of "
        f"{len(tasks)})." + (f" Shortest of DP3: {shortest}." if shortest else "") + so_far,
    ]
