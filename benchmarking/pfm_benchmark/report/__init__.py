"""``pfm-benchmark``'s report: a record to markdown (``docs/RESULTS*.md``) and its two plots.

The sections (:mod:`.sections`) read one :class:`~.sections.View` of the record: the head, the
machine, the budget, the success table (the paper's or DP3's published numbers beside ours), other
budgets, the k sweep, the paper's claims (:mod:`.claims`), every evaluation, what did not run,
notes, and how to reproduce it. The numbers are :mod:`.numbers`', the plots :mod:`.plots`'.
"""

from __future__ import annotations

from pathlib import Path

from pfm_benchmark.report.plots import plot_k, plot_success
from pfm_benchmark.report.sections import View, render, render_markdown


def write_report(
    results: dict, results_path: Path, other_records: list[dict] = (), record_path: str | None = None
) -> tuple[Path, Path]:
    """The report of ``results`` at ``results_path`` and its two plots beside it
    (``other_records``: ``--compare-with``'s; ``record_path``: the record it can be written again
    from); returns the plots' paths."""
    results_path.parent.mkdir(parents=True, exist_ok=True)
    stem = results_path.stem.lower()
    success_png = results_path.with_name(f"{stem}_success.png")
    k_png = results_path.with_name(f"{stem}_k.png")
    view = View.of(results, (success_png.name, k_png.name), other_records, record_path)
    plot_success(view, success_png)
    plot_k(view, k_png)
    results_path.write_text(render(view))
    return success_png, k_png


__all__ = ["View", "render_markdown", "write_report"]
