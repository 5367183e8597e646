"""The report's sections, each a function of one :class:`View` of the record that returns its
markdown lines (none where the section has nothing to say); :func:`render_markdown` joins them in
the report's order: the head, the machine, the budget, the tables and their plots, the runs not
made, notes, and how to reproduce it."""

from __future__ import annotations

import shlex
from dataclasses import dataclass, field

from lerobot_pointflowmatch.envs.metaworld.defaults import EPISODE_STEPS
from lerobot_pointflowmatch.envs.metaworld.tasks import BENCHMARK_TASKS
from pfm_benchmark import record as records
from pfm_benchmark.budgets import BUDGETS, METHODS
from pfm_benchmark.report.claims import claims_section
from pfm_benchmark.report.numbers import (
    DP3_PUBLISHED,
    IMAGE_DP_PUBLISHED,
    PAPER_K,
    PAPER_KS,
    PAPER_MEAN,
    across_tasks,
    best5_stats,
    best5_value,
    cell,
    compared_tasks,
    k_sweep_view,
    k_value,
    main_value,
    mean_std,
    number,
    published,
    seeds_with_result,
    short_label,
    success_stats,
    swept_ks,
    table_methods,
)
from pfm_benchmark.report.whole_table import is_whole_table, whole_table_lines
from pfm_benchmark.settings import Settings


@dataclass(frozen=True)
class View:
    """What the sections read: the record, its (the invocation's) settings, and the report's
    choices made once: its methods, the k swept, the tasks each table's means are over.

    Attributes:
        results: the record, with the invocation's top-level fields.
        settings: its settings (the invocation's).
        methods: the settings' methods, then any other with runs on these tasks.
        ks: every k swept on these tasks.
        compared: the tasks every trained method ran (the means' tasks).
        k_methods, k_tasks: the k-swept methods and the tasks all of them ran.
        png_names: the plots' file names, beside the report.
        others: other records set beside this one (``--compare-with``): {"path", "record", "differs"}.
        record_path: the record the report can be written again from (``--results-json``), if any.
    """

    results: dict
    settings: Settings
    methods: list[str]
    ks: list[int]
    compared: list[str]
    k_methods: list[str]
    k_tasks: list[str]
    png_names: tuple[str, str] = ("results_success.png", "results_k.png")
    others: list[dict] = field(default_factory=list)
    record_path: str | None = None

    @classmethod
    def of(
        cls,
        results: dict,
        png_names: tuple[str, str] = ("results_success.png", "results_k.png"),
        others: list[dict] = (),
        record_path: str | None = None,
    ) -> View:
        settings = Settings.from_json(results["settings"])
        tasks = list(settings.tasks)
        methods = table_methods(results, tasks)
        k_methods, k_tasks = k_sweep_view(results, tasks, methods)
        return cls(
            results=results,
            settings=settings,
            methods=methods,
            ks=swept_ks(results, tasks),
            compared=compared_tasks(results, tasks, methods) or tasks,
            k_methods=k_methods,
            k_tasks=k_tasks,
            png_names=tuple(png_names),
            others=list(others),
            record_path=record_path,
        )

    @property
    def tasks(self) -> list[str]:
        return list(self.settings.tasks)

    @property
    def metaworld(self) -> bool:
        return self.settings.suite == "metaworld"


def render_markdown(
    results: dict,
    png_names: tuple[str, str] = ("results_success.png", "results_k.png"),
    other_records: list[dict] = (),
    record_path: str | None = None,
) -> str:
    """The report of ``results`` (a record with the invocation's fields: settings, machine,
    invocation, ...); ``other_records``: see :func:`other_budgets_section`; ``record_path``: the
    record it can be written again from."""
    return render(View.of(results, png_names, other_records, record_path))


def render(view: View) -> str:
    """The report: every section of :data:`SECTIONS` in turn."""
    return "\n".join(line for section in SECTIONS for line in section(view))


# ----------------------------------------------------------------------------- head
def head_section(view: View) -> list[str]:
    """The title, a CI run's warning, the note, and what made the runs."""
    s, results = view.settings, view.results
    lines = ["# Results: Meta-World" if view.metaworld else "# Results", ""]
    if s.budget.endswith("ci"):
        lines += [
            "> **CI-budget smoke run.** A few training steps and two short evaluation episodes: this "
            "checks that the pipeline runs end to end; the success rates below say nothing about the "
            "methods. Regenerate with a real budget (see [How to reproduce](#how-to-reproduce)).",
            "",
        ]
    if results.get("note"):
        lines += [f"> {results['note']}", ""]
    minutes = results.get("total_minutes")
    took = f"{minutes:.1f} min; " if isinstance(minutes, (int, float)) else ""
    lines += [
        f"Made by `{results['invocation']}`, last run on {results.get('date', '?')} ({took}its CLIs, "
        f"re-used runs included, took {records.cli_minutes(results):.0f} min). Every method trains on "
        "the same demos with the same budget and is evaluated on the same episodes, whose seeds the "
        "demos never used.",
        "",
    ]
    return lines


def machine_section(view: View) -> list[str]:
    """Where the runs ran, and which commits and software stacks made them (one record can span
    code changes and venvs)."""
    machine = view.results.get("machine", {})
    commits = records.training_commits(view.results)
    software = records.software_counts(view.results)
    stack = machine.get("software") or (
        f"python {machine.get('python')}, torch {machine.get('torch')}, lerobot {machine.get('lerobot')}"
    )
    return [
        "## Machine",
        "",
        "| | |",
        "|---|---|",
        f"| CPU | {machine.get('cpu', '?')} ({machine.get('cores', '?')} cores) |",
        f"| GPU | {machine.get('gpu') or 'none'} (device `{machine.get('device', view.settings.device)}`) |",
        f"| software | {stack} |",
        f"| platform | {machine.get('platform', '?')} |",
        f"| commit | {machine.get('commit') or '?'} (the last invocation's) |",
        *([f"| trainings made at | {_counts(commits)} |"] if commits else []),
        *(f"| {what} made with | {_counts(counts)} |" for what, counts in software.items() if counts),
        "",
    ]


def _counts(counts) -> str:
    """``name (n), ...``, the most frequent first (then by name)."""
    return ", ".join(
        f"{name} ({n})" for name, n in sorted(counts.items(), key=lambda item: (-item[1], item[0]))
    )


def budget_section(view: View) -> list[str]:
    """The budget preset and every setting the numbers depend on."""
    s = view.settings
    budget = BUDGETS.get(s.budget)
    default_cameras = "corner2 (DP3's camera)" if view.metaworld else "the four default cameras"
    cameras = "cameras " + ", ".join(s.cameras) if s.cameras else default_cameras
    periodic_whose = (
        f"training of {', '.join(f'`{m}`' for m in s.periodic_methods)}"
        if s.periodic_methods is not None
        else "PointFlowMatch training"
    )
    return [
        "## Budget",
        "",
        f"Preset `{s.budget}`" + (f": {budget.description}." if budget else "."),
        "",
        "| | |",
        "|---|---|",
        f"| tasks | {', '.join(f'`{t}`' for t in view.tasks)} |",
        f"| demos per task | {s.num_episodes} scripted-expert episodes (`pfm-record`), the same for all |",
        f"| observations | {s.points}-point clouds from {cameras}; the `{s.image_camera}` RGB image at "
        f"{s.image_size} x {s.image_size} for the image one |",
        f"| training | {s.steps} steps, batch {s.batch_size}, per training seed "
        f"{', '.join(map(str, s.seeds))} (`lerobot-train --seed`) |",
        f"| evaluation | {s.eval_episodes} episodes per run (`lerobot-eval`, seeds {s.eval_seed} + i), "
        f"{episode_limit(s.episode_length, view.metaworld)} |",
        f"| k sweep | {k_sweep_text(view.ks, list(s.ks))} |",
        *(
            [
                f"| periodic evaluations | {s.periodic_evals} checkpoints of each {periodic_whose} "
                f"(every {s.steps // s.periodic_evals} steps), {s.periodic_episodes} episodes each "
                "(for DP3's statistic) |"
            ]
            if s.periodic_evals
            else []
        ),
        *(
            [f"| trainings | the demos and checkpoints of `{s.trainings_from}`, evaluated anew |"]
            if s.trainings_from
            else []
        ),
        f"| PointFlowMatch flags | {' '.join(f'`{f}`' for f in s.pfm_flags) or 'the CPU preset'} |",
        f"| diffusion flags | {' '.join(f'`{f}`' for f in s.diffusion_flags) or 'LeRobot defaults'} |",
        "",
    ]


def episode_limit(episode_length: int | None, metaworld: bool) -> str:
    """How long an evaluation episode may last, in the suite's units."""
    if metaworld:  # env steps of 4-D actions; an episode ends at its first success (DP3's rule)
        return f"at most {episode_length or EPISODE_STEPS} steps, success at the first successful one"
    return f"time limit {episode_length or 'the task default'} ticks"


def k_sweep_text(ks: list[int], own_ks: list[int]) -> str:
    """The budget table's k sweep: every k the report shows, and, where some are not in this
    invocation's ``own_ks``, that those come from runs another invocation made into the same
    record (the 12-task table shows the methods study's sweep of its trainings)."""
    if not ks:
        return "none"
    text = ", ".join(map(str, ks)) + " (CFM and DDIM)"
    if set(ks) - set(own_ks):
        own = ", ".join(map(str, own_ks)) if own_ks else "none"
        text += f"; this run's own: {own}, the others from runs of other invocations in this record"
    return text


# ----------------------------------------------------------------------------- the tables
def success_section(view: View) -> list[str]:
    """``## Success rate (%)``: methods x tasks, the seeds behind each, the plot; beyond DP3's 12
    Meta-World tasks, a row per task (:mod:`~pfm_benchmark.report.whole_table`)."""
    results, tasks, methods = view.results, view.tasks, view.methods
    trained = [m for m in methods if METHODS[m].policy_type == "pointflowmatch"]
    if view.metaworld and is_whole_table(tasks) and trained:
        return [
            "## Success rate (%)",
            "",
            *whole_table_lines(results, tasks, trained[0]),
            "",
            METAWORLD_NOTES[1],
            "",
            f"![success per task]({view.png_names[0]})",
            "",
        ]
    return [
        "## Success rate (%)",
        "",
        "Mean ± standard deviation over training seeds (n = number of seeds with a result); the mean "
        "column averages the tasks per seed first. Each method at its default inference steps "
        "(PointFlowMatch's preset k, LeRobot diffusion's 100 DDPM steps).",
        "",
        *success_table(results, tasks, methods, view.metaworld),
        "",
        "Training seeds with a final result, per task (fewest to most where the tasks differ): "
        + ", ".join(f"{m} {seeds_with_result(results, tasks, m)}" for m in methods)
        + ".",
        *(
            [*METAWORLD_NOTES, *target_lines(results, tasks, methods)]
            if view.metaworld
            else [
                "The paper's column is the mean over its 8 RLBench tasks (100 episodes x 3 seeds, k = 50, "
                "far larger training budget): **a different benchmark**, for reference only, not comparable "
                "cell by cell."
            ]
        ),
        "",
        f"![success per task]({view.png_names[0]})",
        "",
    ]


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
        name = (
            f"{METHODS[m].label}, final checkpoint"
            if metaworld and not METHODS[m].rollout
            else METHODS[m].label
        )
        paper = PAPER_MEAN.get(m)
        tail = "" if metaworld else f" {paper if paper else '–'} |"
        lines.append(f"| {name} | " + " | ".join(row) + " |" + tail)
    if metaworld:
        lines += metaworld_rows(results, tasks, methods)
    return lines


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


def target_lines(results: dict, tasks: list[str], methods: list[str]) -> list[str]:
    """Meta-World: where the first PointFlowMatch method stands against DP3's published success,
    by DP3's statistic (the like-with-like one): on how many tasks at or above, the mean, and by
    how much each short task falls short; with the target when ``tasks`` are the 12 of the
    benchmark (at or above on at least 8 and on the mean)."""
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


def other_budgets_section(view: View) -> list[str]:
    """``## Other budgets``: the trained methods of other records of the suite (``--compare-with``)
    on the same tasks, beside this report's."""
    if not view.others:
        return []
    results, tasks, metaworld = view.results, view.tasks, view.metaworld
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
    for record in (results, *(other["record"] for other in view.others)):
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
    for other in view.others:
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


def same_tasks_section(view: View) -> list[str]:
    """``## Every method on the same N tasks``, where some methods ran on only some tasks."""
    if len(view.compared) >= len(view.tasks):
        return []
    return [
        f"## Every method on the same {len(view.compared)} tasks",
        "",
        "Some methods ran on only some of the tasks (their mean above is left out); here every "
        f"method on the {len(view.compared)} tasks all of them ran, with means over those."
        + (k_tasks_text(view.k_tasks, view.compared) if view.ks else ""),
        "",
        *success_table(view.results, view.compared, view.methods, view.metaworld),
        "",
    ]


def k_tasks_text(k_tasks: list[str], compared: list[str]) -> str:
    """The sentence that says which tasks the k sweep and the claims read: the same as the
    table's, or more (every PointFlowMatch method ran there, a baseline did not)."""
    if k_tasks == compared:
        return " The k sweep and the paper's claims below are over these tasks too."
    return (
        f" The k sweep and the paper's claims below compare PointFlowMatch's methods only and are over "
        f"the {len(k_tasks)} tasks all of those ran."
    )


def k_section(view: View) -> list[str]:
    """``## Inference steps k``: success and latency against k, ours beside the paper's, its plot,
    and each task's sweep."""
    if not (view.k_methods and view.ks):
        return []
    results, ks, k_tasks = view.results, view.ks, view.k_tasks
    lines = [
        "## Inference steps k",
        "",
        "Success (%) and latency (ms per policy call) against k, mean over the tasks per seed, then "
        "mean ± std over seeds"
        + (f" (the tasks: {', '.join(f'`{t}`' for t in k_tasks)})" if len(k_tasks) < len(view.tasks) else "")
        + ". Latency: median of repeated calls on one fixed observation (see "
        "Notes); the paper's times are as printed there (hardware not stated).",
        "",
        "| | " + " | ".join(f"k = {k}" for k in ks) + " |",
        "|---|" + "---:|" * len(ks),
    ]
    for m in view.k_methods:
        name = short_label(m)
        for key, unit in (("success", "success (%)"), ("latency_ms", "latency (ms)")):
            ours = [
                cell(across_tasks(results, m, k_tasks, lambda e, k=k, key=key: k_value(e, k, key)))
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
        f"![success and latency against k]({view.png_names[1]})",
        "",
    ]
    per_task = k_per_task_lines(results, view.tasks, view.k_methods, ks)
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
    return lines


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


def paper_claims_section(view: View) -> list[str]:
    return claims_section(view.results, view.k_tasks, view.ks)


def per_run_section(view: View) -> list[str]:
    """``## Per run``: a row per sub-run (task, method, seed), folded: its final evaluation, its k
    sweep and its periodic evaluations side by side, its latency and times."""
    runs = [
        (t, m, seed, entry)
        for t in view.tasks
        for m in view.methods
        for seed, entry in sorted(view.results["runs"].get(t, {}).get(m, {}).items(), key=lambda x: int(x[0]))
    ]
    steps = sorted({int(at) for *_, entry in runs for at in entry.get("periodic", {})})
    header = ["task", "method", "seed", "preset k", "success (%)", "episodes", *(f"k = {k}" for k in view.ks)]
    if steps:
        header.append("periodic (%) at steps " + ", ".join(map(str, steps)))
    header += ["latency (ms)", "train (s)", "eval (s)"]
    lines = [
        "## Per run",
        "",
        "<details><summary>Every sub-run</summary>",
        "",
        "Success (%) of the final checkpoint at its preset k, at each k of the sweep, and of the "
        "periodic evaluations along the training; the policy call's latency at the preset k; the "
        "training's seconds and those of all the sub-run's evaluations.",
        "",
        "| " + " | ".join(header) + " |",
        "|---|---|" + "---:|" * (len(header) - 2),
    ]
    for t, m, seed, entry in runs:
        main = entry.get("main", {})
        preset = main.get("num_inference_steps")
        row = [t, m, seed, str(preset) if preset else "–", number(main.get("success"), 0)]
        row.append(str(main.get("n_episodes", "–")))
        row += [number(k_value(entry, k, "success"), 0) for k in view.ks]
        if steps:
            periodic = entry.get("periodic", {})
            values = [number(periodic.get(str(at), {}).get("success"), 0) for at in steps]
            row.append(" / ".join(values) if periodic else "–")
        evals = [r.get("eval_seconds") for r in records.evaluations(entry)]
        known = [v for v in evals if isinstance(v, (int, float)) and v == v]
        row += [
            number(main.get("latency_ms"), 1),
            number(entry.get("train_seconds"), 0),
            number(sum(known), 0) if known else "–",
        ]
        lines.append("| " + " | ".join(row) + " |")
    return lines + ["", "</details>", ""]


# ----------------------------------------------------------------------------- what did not run
def status_section(view: View) -> list[str]:
    """What failed, what has not run yet, what was skipped, and the runs trained again."""
    results, lines = view.results, []
    if results.get("failures"):
        lines += ["## Failures", "", *(f"- {f}" for f in results["failures"]), ""]
    if results.get("missing"):
        lines += [
            "## Not run yet",
            "",
            f"{len(results['missing'])} run(s) of this budget had not finished when the report was written; "
            "their cells are missing above (paths in the run directory). `--resume` runs them:",
            "",
            *(f"- `{m}`" for m in results["missing"]),
            "",
        ]
    if results.get("skipped"):
        lines += ["## Skipped", "", *(f"- {f}" for f in results["skipped"]), ""]
    if results.get("replaced"):
        lines += replaced_section(results["replaced"])
    return lines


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


# ----------------------------------------------------------------------------- notes, reproducing
def notes_section(view: View) -> list[str]:
    chance = (
        "every step (uniform in Meta-World's action box [-1, 1]^4"
        if view.metaworld
        else "every tick (xyz uniform in the box the demos' actions span, a uniformly random rotation, a "
        "random gripper opening"
    )
    return [
        "## Notes",
        "",
        "- Latency is measured by `pfm-benchmark` itself, not by lerobot-eval: the checkpoint is loaded "
        "in-process, the first observation of evaluation episode 0 is converted as lerobot-eval converts "
        "it, and one call is `policy.reset()` + pre-processor + `select_action` + post-processor, so the "
        "queue is empty and the whole chunk is predicted (encoding plus k integration or denoising "
        f"steps); median of the budget's repeats after a warm-up, {view.settings.threads} torch thread(s). "
        "Both PointFlowMatch and LeRobot's diffusion then execute `n_action_steps` actions from that "
        "chunk before the next prediction (see the per-run table).",
        "- A run's success is lerobot-eval's `pc_success` from its `eval_info.json`.",
        "- Chance level (`random_actions`): the same evaluation episodes driven by a new random action "
        f"{chance}; its seed is the training seed's), counted by the task's own success rule. A method "
        "is only as good as its margin over this row.",
        "- Expert (`expert`): the scripted expert that recorded the demos, on the same evaluation "
        "episodes (seeds the demos never used).",
        "",
    ]


def reproduce_section(view: View) -> list[str]:
    """``## How to reproduce``: the one command that runs it all again, and the one that writes
    this report again from its record; every command behind a number is in the record."""
    results = view.results
    budget = BUDGETS.get(view.settings.budget)
    cost = (
        f"; the budget's estimated cost: about {budget.estimated_process_hours:g} process-hours"
        if budget and budget.estimated_process_hours is not None
        else ""
    )
    lines = [
        "## How to reproduce",
        "",
        f"Run it again from scratch (add `--resume --output-dir <dir>` to continue an interrupted "
        f"run{cost}):",
        "",
        "```bash",
        results["invocation"],
        "```",
        "",
    ]
    if view.record_path:
        again = (
            f"{results['invocation']} --resume --report-only --results-json {shlex.quote(view.record_path)}"
        )
        # --report-only writes no record: its --note lives on only in this command.
        again += f" --note {shlex.quote(results['note'])}" if results.get("note") else ""
        lines += [
            f"Write this report again from the record of its runs (`{view.record_path}`: every result and "
            "the command that made it, paths relative to the run directory), running nothing:",
            "",
            "```bash",
            again,
            "```",
            "",
        ]
    return lines


SECTIONS = (
    head_section,
    machine_section,
    budget_section,
    success_section,
    other_budgets_section,
    same_tasks_section,
    k_section,
    paper_claims_section,
    per_run_section,
    status_section,
    notes_section,
    reproduce_section,
)
