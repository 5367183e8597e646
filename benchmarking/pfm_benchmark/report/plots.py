"""The report's two plots: success per task and method (:func:`plot_success`), success and
latency against k (:func:`plot_k`), each drawn from the same :class:`~.sections.View` as the tables."""

from __future__ import annotations

from pathlib import Path

from pfm_benchmark.budgets import METHODS
from pfm_benchmark.report.numbers import (
    DP3_PUBLISHED,
    PAPER_K,
    PAPER_KS,
    PAPER_MEAN,
    across_tasks,
    k_value,
    main_value,
    published,
    short_label,
    success_stats,
)
from pfm_benchmark.report.sections import View


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_success(view: View, path: Path) -> None:
    """Bars of success per task and method, and their mean; the paper's means (Panda) or DP3's
    published numbers (Meta-World) as marks."""
    plt = pyplot()
    results, tasks, methods, metaworld = view.results, view.tasks, view.methods, view.metaworld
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
    ax.set_title(f"success over training seeds ({checkpoint}budget {view.settings.budget})")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def plot_k(view: View, path: Path) -> None:
    """Success and latency against k of the k-swept methods, ours beside the paper's."""
    plt = pyplot()
    results, ks, k_tasks = view.results, view.ks, view.k_tasks
    fig, (ax_s, ax_t) = plt.subplots(1, 2, figsize=(9, 3.6))
    for m in view.k_methods:
        name = short_label(m)
        for ax, key in ((ax_s, "success"), (ax_t, "latency_ms")):
            stats = [
                across_tasks(results, m, k_tasks, lambda e, k=k, key=key: k_value(e, k, key)) for k in ks
            ]
            pts = [(k, st) for k, st in zip(ks, stats, strict=True) if st]
            color = None
            if pts:
                line = ax.errorbar(
                    [k for k, _ in pts], [st[0] for _, st in pts], yerr=[st[1] for _, st in pts],
                    marker="o", capsize=3, label=f"{name} (ours)",
                )  # fmt: skip
                color = line[0].get_color()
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
    fig.suptitle(
        f"success and latency against k (budget {view.settings.budget}; paper: RLBench, other hardware)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
