"""The report's numbers, read from a record: per task and method the mean and spread over training
seeds, the means over tasks (per seed first), DP3's statistic, and the published numbers set
beside ours. Every function reads a record (:mod:`~pfm_benchmark.record`) as it is, so another
budget's record (``--compare-with``) is read alike."""

from __future__ import annotations

import math
import statistics

from lerobot_pointflowmatch.envs.metaworld.tasks import PUBLISHED
from pfm_benchmark.budgets import METHODS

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
    values = [PUBLISHED[t][column] if t in PUBLISHED else None for t in tasks]
    known = [v[0] for v in values if v]
    return values, statistics.fmean(known) if known and len(known) == len(tasks) else None


def main_value(entry: dict, key: str = "success"):
    return entry.get("main", {}).get(key)


def k_value(entry: dict, k: int, key: str):
    return entry.get("k", {}).get(str(k), {}).get(key)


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
