"""The report, section by section, from made-up records; and the committed reports written again
from their records (``--report-only``), table for table."""

from __future__ import annotations

import json
import shlex
import statistics
from pathlib import Path

import pytest
from benchmark_helpers import REPOSITORY, TASKS, fake_results, settings_of, table_rows

from pfm_benchmark import cli
from pfm_benchmark.budgets import METHODS
from pfm_benchmark.report import claims, sections, write_report
from pfm_benchmark.report.numbers import best5_value, short_label
from pfm_benchmark.report.sections import SECTIONS, View, render_markdown


def test_the_report_is_its_sections_in_order_each_on_its_own():
    view = View.of(fake_results())
    parts = {section.__name__: section(view) for section in SECTIONS}
    assert all(isinstance(line, str) for lines in parts.values() for line in lines)
    assert render_markdown(fake_results()) == "\n".join(line for lines in parts.values() for line in lines)
    assert parts["head_section"][0] == "# Results"
    assert (
        "Made by `pfm-benchmark --budget cpu`, last run on 2026-01-01 00:00 (12.0 min;"
        in parts["head_section"][2]
    )
    assert parts["budget_section"][0] == "## Budget" and "| training | 500 steps, batch 16" in "\n".join(
        parts["budget_section"]
    )
    assert parts["other_budgets_section"] == [] and parts["same_tasks_section"] == []  # nothing to say
    assert parts["status_section"] == []
    reproduce = parts["reproduce_section"]
    assert reproduce[0] == "## How to reproduce" and "pfm-benchmark --budget cpu" in reproduce
    assert not any("--report-only" in line for line in reproduce)  # no record to write it from
    with_record = sections.reproduce_section(View.of(fake_results(), record_path="docs/runs/x.json"))
    assert "pfm-benchmark --budget cpu --resume --report-only --results-json docs/runs/x.json" in with_record


def test_markdown_table_from_a_record():
    results = fake_results()
    markdown = render_markdown(results)
    (header,) = table_rows(markdown, "method")
    assert header == ["method", "`close_door`", "`open_box`", "mean", "paper (RLBench, 8 tasks)"]
    (cfm,) = table_rows(markdown, "PointFlowMatch (points, CFM / clean chunk)")
    # close_door: seeds 10 and 30; open_box: 20 and 40; per-seed task means 15 and 35.
    # The paper's numbers stand beside its own parametrizations only (CFM / velocity, DDIM / noise).
    assert cfm[1:] == ["20.0 ± 14.1", "30.0 ± 14.1", "25.0 ± 14.1", "–"]
    assert table_rows(markdown, "points + CFM / velocity")[0][1:] == cfm[1:-1] + ["67.8"]
    assert table_rows(markdown, "Diffusion Policy")[0][-1] == "18.7"
    assert table_rows(markdown, "points + DDIM / noise")[0][-1] == "68.0"
    assert table_rows(markdown, "points + DDIM / clean chunk")[0][-1] == "–"
    assert table_rows(markdown, "points + CFM on SO(3) / velocity")[0][-1] == "67.4"
    assert table_rows(markdown, "Random actions")[0][-1] == "–"  # chance level: no paper number
    # The k table: every objective and parametrization, ours beside the paper's at the same k.
    for name in (
        "CFM / clean chunk",
        "CFM / velocity",
        "DDIM / noise",
        "DDIM / clean chunk",
        "CFM on SO(3) / velocity",
    ):
        assert table_rows(markdown, f"{name} success (%), ours")[0][1:] == [
            "10.0 ± 0.0",
            "20.0 ± 0.0",
            "40.0 ± 0.0",
        ]
    assert table_rows(markdown, "CFM / velocity success (%), paper")[0][1:] == ["36.8", "61.9", "66.0"]
    assert not table_rows(markdown, "CFM / clean chunk success (%), paper")
    assert table_rows(markdown, "DDIM / noise latency (ms), ours")[0][1:] == [
        "2.5 ± 0.7",
        "4.5 ± 0.7",
        "8.5 ± 0.7",
    ]
    assert table_rows(markdown, "DDIM / noise latency (ms), paper")[0][1:] == ["30", "50", "89"]
    for text in ("Test CPU (2 cores)", "lerobot 0.4.4", "pfm-benchmark --budget cpu"):
        assert text in markdown
    assert (
        "CI-budget smoke run" not in markdown and "lerobot-train --policy" not in markdown
    )  # commands: the record's
    # Per run: a row per sub-run, its k sweep beside its final evaluation.
    (row,) = [r for r in table_rows(markdown, "open_box | pfm_ddim | 1")]
    assert row == ["open_box", "pfm_ddim", "1", "10", "40", "10", "10", "20", "40", "5.0", "60", "36"]
    # A missing seed leaves the cell on the other seed and the mean column on complete seeds.
    del results["runs"]["open_box"]["pfm_cfm"]["1"]
    markdown = render_markdown(results)
    assert table_rows(markdown, "PointFlowMatch (points, CFM / clean chunk)")[0][1:4] == [
        "20.0 ± 14.1",
        "20.0",
        "15.0",
    ]


def test_the_report_and_its_plots_are_written_beside_each_other(tmp_path):
    success_png, k_png = write_report(fake_results(), tmp_path / "RESULTS.md")
    assert success_png.name == "results_success.png" and k_png.name == "results_k.png"
    assert success_png.stat().st_size > 1000 and k_png.stat().st_size > 1000
    assert "![success per task](results_success.png)" in (tmp_path / "RESULTS.md").read_text()


def test_the_machine_table_counts_the_commits_and_software_of_the_runs():
    results = fake_results()
    runs = results["runs"]["close_door"]
    runs["pfm_cfm"]["0"]["train_commit"] = runs["pfm_cfm"]["1"]["train_commit"] = "abc1234"
    runs["pfm_cfm"]["0"]["train_software"] = runs["pfm_cfm"]["0"]["main"]["software"] = "mujoco 4.2.0"
    results["machine"]["software"] = "python 3.12, mujoco 4.2.0"
    markdown = render_markdown(results)
    trainings = sum(
        "train_seconds" in e
        for methods in results["runs"].values()
        for s in methods.values()
        for e in s.values()
    )
    # The most frequent first.
    assert f"| trainings made at | unknown ({trainings - 2}), abc1234 (2) |" in markdown
    assert f"| trainings made with | unrecorded ({trainings - 1}), mujoco 4.2.0 (1) |" in markdown
    assert "| software | python 3.12, mujoco 4.2.0 |" in markdown


def test_methods_run_on_some_tasks_get_a_table_of_their_own(tmp_path):
    """A record that holds a main run (CFM and the chance level on every task) and a methods study
    on some tasks (Meta-World's): either invocation's settings show every method; means, the k
    sweep and the claims are over the tasks every method ran."""
    results = fake_results()
    study = ("pfm_cfm_velocity", "pfm_ddim", "pfm_ddim_sample", "diffusion_images")
    for method in METHODS:
        if method not in ("pfm_cfm", "random_actions", "expert", *study):
            for task in TASKS:
                results["runs"][task].pop(method)
    for method in study:
        results["runs"]["open_box"].pop(method)  # the study ran on close_door only
    results["settings"] |= {"methods": ["pfm_cfm", "random_actions", "expert"], "ks": []}
    markdown = render_markdown(results)
    velocity = table_rows(markdown, "points + CFM / velocity")
    assert velocity[0][1:4] == ["20.0 ± 14.1", "–", "–"]  # the main table lists it, its mean left out
    assert table_rows(markdown, "PointFlowMatch (points, CFM / clean chunk)")[0][3] == "25.0 ± 14.1"
    assert "## Every method on the same 1 tasks" in markdown
    assert velocity[1][1:3] == ["20.0 ± 14.1", "20.0 ± 14.1"]
    assert table_rows(markdown, "DDIM / noise success (%), ours")[0][1:] == [
        "10.0 ± 0.0",
        "20.0 ± 0.0",
        "40.0 ± 0.0",
    ]
    assert not table_rows(markdown, "points + CFM on SO(3)")  # neither run nor asked for
    assert table_rows(markdown, "k sweep")[0][1] == (
        "1, 2, 4 (CFM and DDIM); this run's own: none, the others from runs of other invocations in this "
        "record"
    )
    write_report(results, tmp_path / "RESULTS.md")  # the plots take the same view
    assert "## Every method on the same" not in render_markdown(fake_results())


def test_a_baseline_on_fewer_tasks_does_not_narrow_the_k_sweep_and_the_claims():
    results = fake_results()
    results["runs"]["open_box"].pop("diffusion_images")
    for method in METHODS.values():
        if method.k_sweep:  # open_box's sweep 20 points above close_door's, so the mean shows both
            for entry in results["runs"]["open_box"][method.name].values():
                for k, evaluation in entry["k"].items():
                    evaluation["success"] = 10.0 * int(k) + 20.0
    markdown = render_markdown(results)
    assert "## Every method on the same 1 tasks" in markdown
    assert "compare PointFlowMatch's methods only and are over the 2 tasks all of those ran" in markdown
    assert table_rows(markdown, "DDIM / noise success (%), ours")[0][1:] == [
        "20.0 ± 0.0",
        "30.0 ± 0.0",
        "50.0 ± 0.0",
    ]
    rows = {(r[0], r[1].split(":")[0]): r for r in table_rows(markdown, "(")}
    k1 = rows[("(b) CFM far ahead of DDIM at k = 1 (paper: 36.8 vs 19.4)", "paper's")]
    assert k1[5].endswith(", 4)")  # pairs on 2 tasks x 2 seeds, not on close_door's 2 alone


def test_a_partial_study_shows_each_tasks_k_sweep_where_the_means_cannot():
    results = fake_results()
    results["runs"]["close_door"].pop("pfm_ddim")
    results["runs"]["open_box"].pop("pfm_cfm_velocity")
    del results["runs"]["open_box"]["pfm_ddim"]["1"]["k"]  # seed 1 of DDIM: no k sweep
    markdown = render_markdown(results)
    assert table_rows(markdown, "DDIM / noise success (%), ours")[0][1:] == ["–", "–", "–"]
    assert "Success (%) against k per task" in markdown
    (header,) = table_rows(markdown, "task | method | k = 1")
    assert header == ["task", "method", "k = 1", "k = 2", "k = 4", "preset k", "seeds"]
    rows = {tuple(r[:2]): r[2:] for r in table_rows(markdown, "`")}
    assert rows[("`close_door`", "CFM / velocity")] == [
        "10.0 ± 0.0",
        "20.0 ± 0.0",
        "40.0 ± 0.0",
        "20.0 ± 14.1",
        "2",
    ]
    assert rows[("`open_box`", "DDIM / noise")] == ["10.0", "20.0", "40.0", "30.0 ± 14.1", "1"]
    assert ("`close_door`", "DDIM / noise") not in rows and ("`open_box`", "CFM / velocity") not in rows
    assert not sections.k_per_task_lines(results, TASKS, ["pfm_ddim"], [8])  # no k = 8 ran


def test_the_paper_claims_section_reads_paired_differences():
    results = fake_results()  # 2 tasks x 2 seeds, k swept 1, 2, 4

    def put(method: str, k, values: list[float]) -> None:
        cells = [(t, s) for t in TASKS for s in ("0", "1")]
        for (task, seed), value in zip(cells, values, strict=True):
            entry = results["runs"][task][method][seed]
            (entry["main"] if k == "default" else entry["k"][str(k)])["success"] = value

    put("pfm_cfm_velocity", 1, [60, 62, 58, 64])  # CFM far ahead at k = 1: holds
    put("pfm_ddim", 1, [20, 18, 22, 20])
    put("pfm_cfm_velocity", 2, [40, 50, 30, 44])  # at k = 2: the same, not shown
    put("pfm_ddim", 2, [40, 50, 30, 44])
    put("pfm_cfm_velocity", 4, [50, 52, 48, 51])  # k = 4 stands for k = 50: within 10 points
    put("pfm_ddim", 4, [49, 53, 47, 50])
    put("pfm_cfm", 4, [90, 92, 88, 90])  # clean chunk: DDIM far behind, "matches" does not hold
    put("pfm_ddim_sample", 4, [40, 42, 38, 40])
    markdown = render_markdown(results)
    assert "## The paper's claims" in markdown
    rows = {(r[0], r[1].split(":")[0]): r for r in table_rows(markdown, "(")}
    k1 = rows[("(b) CFM far ahead of DDIM at k = 1 (paper: 36.8 vs 19.4)", "paper's")]
    assert k1[1] == "paper's: CFM / velocity vs DDIM / noise" and k1[2] == "1"
    assert k1[3] == "61.0 ± 2.8" and k1[4] == "20.0 ± 1.4"  # per seed the tasks' mean, then over seeds
    assert k1[5].startswith("+41.0 (") and k1[5].endswith(", 4)") and k1[6] == "holds"
    k2 = rows[("(b) CFM far ahead of DDIM at k = 2 (paper: 61.9 vs 13.5)", "paper's")]
    assert k2[5] == "+0.0 (+0.0 to +0.0, 4)" and k2[6].startswith("not shown")
    most = rows[("(b) CFM matches DDIM with many steps (paper: 67.8 vs 68.0 at k = 50)", "paper's")]
    assert most[2] == "4 (largest run)" and most[6] == "holds (within 10 points)"
    clean = rows[("(b) CFM matches DDIM with many steps (paper: 67.8 vs 68.0 at k = 50)", "clean chunk")]
    assert clean[1] == "clean chunk: CFM / clean chunk vs DDIM / clean chunk"
    assert clean[5].startswith("+50.0") and clean[6] == "does not hold: the first ahead"
    # The t interval: differences (1, -1, 1, 1), mean 0.5, sd 1, t(3) = 3.18, so +-3.18 / sqrt(4).
    assert most[5] == "+0.5 (-1.1 to +2.1, 4)"
    euclid = rows[("(c) Euclidean CFM matches CFM on SO(3) (paper: 67.8 vs 67.4)", "paper's")]
    assert euclid[3] == euclid[4] == "25.0 ± 14.1" and euclid[5] == "+0.0 (+0.0 to +0.0, 4)"
    assert euclid[6] == "says nothing: both within 10 points of chance"


def test_claim_verdicts():
    verdict = claims.verdict
    assert verdict("equal", -4.0, 6.0).startswith("holds")
    assert verdict("equal", 12.0, 30.0) == "does not hold: the first ahead"
    assert verdict("equal", -30.0, -12.0) == "does not hold: the second ahead"
    assert verdict("equal", -3.0, 15.0).startswith("undecided")
    assert verdict("ahead", 0.5, 9.0) == "holds"
    assert verdict("ahead", -9.0, -0.5) == "does not hold: the second ahead"
    assert verdict("ahead", -2.0, 9.0).startswith("not shown")
    assert verdict("equal", -4.0, 6.0, both_at_chance=True).startswith("says nothing")
    assert claims.method_of("ddim", "epsilon") == "pfm_ddim"  # the claims pair methods, never a variant


def test_short_labels_drop_only_the_input_and_keep_their_parentheses():
    assert short_label("pfm_cfm") == "CFM / clean chunk"
    assert short_label("pfm_ddim") == "DDIM / noise"
    assert short_label("diffusion_images") == "Diffusion Policy (images, LeRobot `diffusion`)"
    for method in METHODS:
        label = short_label(method)
        assert label and label.count("(") == label.count(")"), (method, label)


def test_the_report_lists_replaced_runs_with_their_old_result_and_why():
    replaced = [
        {"task": "open_drawer", "method": "pfm_cfm_so3", "seed": "0", "entry": {"main": {"success": 6.0}},
         "why": "trained with the old parametrization"},
        {"task": "close_door", "method": "pfm_cfm", "seed": "1", "entry": {"k": {"1": {"success": 50.0}}}},
    ]  # fmt: skip
    lines = sections.replaced_section(replaced)
    assert lines[0] == "## Replaced runs"
    assert (
        "- open_drawer / pfm_cfm_so3 / seed 0: 6 % at the default k; trained with the old parametrization."
        in lines
    )
    assert (
        "- close_door / pfm_cfm / seed 1: no final result; its checkpoint was gone with results missing."
        in lines
    )


def test_dp3s_statistic_is_the_mean_of_the_five_best_periodic_evaluations():
    periodic = {
        str(step): {"success": v} for step, v in zip(range(8), (10, 90, 40, 80, 70, 20, 60, 0), strict=True)
    }
    assert best5_value({"periodic": periodic}) == pytest.approx((90 + 80 + 70 + 60 + 40) / 5)
    assert best5_value({"periodic": {"1": {"success": 30.0}}}) == 30.0  # fewer: all of them
    assert best5_value({}) is None


def metaworld_record(budget: str, final: dict[str, float], periodic: dict[str, list[float]]) -> dict:
    """A record of one CFM training (seed 0) per task of a Meta-World budget."""
    settings = settings_of("--suite", "metaworld", "--budget", budget, "--tasks", *final, "--seeds", "0")
    runs = {}
    for task, success in final.items():
        entry = {
            "train_seconds": 60.0,
            "main": {"success": success, "n_episodes": 50, "eval_seconds": 9.0, "num_inference_steps": 10},
            "periodic": {
                str(100 * (i + 1)): {"success": v, "n_episodes": 10} for i, v in enumerate(periodic[task])
            },
        }
        runs[task] = {"pfm_cfm": {"0": entry}}
    return {"format": 2, "settings": settings.to_json(), "runs": runs, "demos": {}}


def test_the_metaworld_report_measures_the_gap_to_dp3_and_sets_other_budgets_beside_it(tmp_path):
    tasks = ["drawer-open-v3", "push-v3"]  # DP3 published: 100 and 51
    main = metaworld_record(
        "metaworld", {tasks[0]: 100.0, tasks[1]: 20.0}, {tasks[0]: [100.0] * 5, tasks[1]: [40.0] * 5}
    )
    wide = metaworld_record("wide", {tasks[1]: 50.0}, {tasks[1]: [60.0, 50.0, 40.0, 30.0, 20.0, 10.0]})
    main_json, wide_json, results_md = tmp_path / "main.json", tmp_path / "wide.json", tmp_path / "RESULTS.md"
    main_json.write_text(json.dumps(main))
    wide_json.write_text(json.dumps(wide))
    argv = ["--suite", "metaworld", "--budget", "metaworld", "--tasks", *tasks, "--seeds", "0", "--resume"]
    argv += ["--report-only", "--results-json", str(main_json), "--results", str(results_md)]
    cli.main([*argv, "--compare-with", str(wide_json)])
    markdown = results_md.read_text()
    assert "at or above on 1 of the 2 tasks with a result, its mean 70.0 against DP3's 75.5" in markdown
    assert "Short by (points): `push-v3` -11.0." in markdown
    assert "at least 8 of the 12" not in markdown  # the target is the 12 tasks' only
    rows = table_rows(markdown, "`metaworld")
    assert rows[0][:4] == [
        "`metaworld` (this report)",
        "CFM / clean chunk, final checkpoint",
        "100.0",
        "20.0",
    ]
    assert rows[2][1:] == [
        "CFM / clean chunk, final checkpoint",
        "–",
        "50.0",
        "–",
    ]  # no mean without every task
    assert rows[3][1:4] == ["CFM / clean chunk, DP3's statistic", "–", "40.0"]  # the 5 best of 6: 60..20
    assert table_rows(markdown, "DP3 (published)")[-1][2:] == ["100", "51", "75.5"]
    assert "pfm_flags: `--policy.down_dims=[128,256,512]` there only" in markdown
    assert "pfm_cfm 1, random_actions 0, expert 0." in markdown
    assert "training seeds with a result per task: pfm_cfm 0 to 1)" in markdown  # the wide run has push only
    assert json.loads(main_json.read_text()) == main and json.loads(wide_json.read_text()) == wide
    panda_json = tmp_path / "panda.json"
    panda_json.write_text(json.dumps(fake_results()))
    for other, error in (
        (tmp_path / "none.json", "no such record"),
        (panda_json, "a record of the panda suite"),
        (main_json, "this run's own --results-json"),
    ):
        with pytest.raises(SystemExit, match=error):
            cli.main([*argv, "--compare-with", str(other)])


REPORT_ONLY = "Write this report again from the record of its runs"


def regenerate_command(report: Path) -> list[str]:
    """The command a committed report names to write it again from its record."""
    lines = report.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(REPORT_ONLY))
    command = lines[start + 3]
    assert (
        lines[start + 2] == "```bash" and command.startswith("pfm-benchmark ") and "--report-only" in command
    )
    return shlex.split(command)[1:]


def test_report_only_writes_docs_results_metaworld_again_from_its_record_table_for_table(
    tmp_path, monkeypatch
):
    """The command docs/RESULTS_metaworld.md names runs from the repository with the files in it
    and writes the same tables; nothing else is written."""
    report = REPOSITORY / "docs" / "RESULTS_metaworld.md"
    argv = regenerate_command(report)
    at = argv.index("--results")
    assert argv[at + 1] == "docs/RESULTS_metaworld.md"
    argv[at + 1] = str(tmp_path / "RESULTS_metaworld.md")
    record = (REPOSITORY / argv[argv.index("--results-json") + 1]).read_text()
    monkeypatch.chdir(REPOSITORY)
    cli.main(argv)
    assert (REPOSITORY / argv[argv.index("--results-json") + 1]).read_text() == record

    def tables(text: str) -> list[str]:
        return [line for line in text.splitlines() if line.startswith("|")]

    assert tables((tmp_path / "RESULTS_metaworld.md").read_text()) == tables(report.read_text())


def test_a_run_beyond_dp3s_subset_lists_its_tasks_as_rows_with_group_means_and_targets(tmp_path):
    from lerobot_pointflowmatch.envs.metaworld.tasks import TASKS as MT50

    # All 50 tasks on seed 0, one of them on seed 1 too: each task's statistic is DP3's published
    # value + 1 (so at or above on all), but basketball (DP3 98) falls to 60 on seed 0.
    published = json.loads(
        (REPOSITORY / "benchmarking/pfm_benchmark/data/metaworld_published.json").read_text()
    )
    dp3 = {t: published["dp3"][t]["dp3"][0] for t in MT50}
    stat = {t: min(100.0, dp3[t] + 1) for t in MT50} | {"basketball-v3": 60.0}
    record = metaworld_record("metaworld", {t: stat[t] - 5 for t in MT50}, {t: [stat[t]] * 5 for t in MT50})
    record["runs"]["reach-v3"]["pfm_cfm"]["1"] = record["runs"]["reach-v3"]["pfm_cfm"]["0"]
    for task in MT50:
        record["runs"][task]["expert"] = {"0": {"main": {"success": 100.0, "n_episodes": 50}}}
        record["runs"][task]["random_actions"] = {"0": {"main": {"success": 0.0, "n_episodes": 50}}}
    record["settings"]["seeds"], record["settings"]["methods"] = (
        [0, 1],
        ["pfm_cfm", "random_actions", "expert"],
    )
    record_json, results_md = tmp_path / "mt50.json", tmp_path / "RESULTS.md"
    record_json.write_text(json.dumps(record))
    argv = [
        "--suite",
        "metaworld",
        "--budget",
        "metaworld",
        "--tasks",
        *MT50,
        "--seeds",
        "0",
        "1",
        "--resume",
    ]
    cli.main([*argv, "--report-only", "--results-json", str(record_json), "--results", str(results_md)])
    markdown = results_md.read_text()
    groups_named = ("easy", "medium", "hard", "very hard")
    rows = {r[1].strip("`"): r for r in table_rows(markdown, "") if len(r) == 10 and r[0] in groups_named}
    assert set(rows) == set(MT50)
    basket = published["dp3"]["basketball-v3"]
    assert rows["basketball-v3"] == [
        "medium", "`basketball-v3`", "1", "100", "0", "55.0", "60.0",
        "{:g} ± {:g}".format(*basket["dp3"]), "{:g} ± {:g}".format(*basket["diffusion_policy"]), "-38.0",
    ]  # fmt: skip
    assert rows["reach-v3"][2] == "2" and rows["reach-v3"][6] == f"{stat['reach-v3']:.1f} ± 0.0"
    groups = {
        row[0]: row
        for row in table_rows(markdown, "")
        if row[0] in ("easy", "medium", "hard", "very hard", "all") and row[1].isdigit()
    }
    assert [groups[g][1] for g in ("easy", "medium", "hard", "very hard", "all")] == [
        "28",
        "11",
        "6",
        "5",
        "50",
    ]
    assert (
        groups["easy"][4] == "90.9" and groups["all"][4] == "73.1"
    )  # DP3's group means and its 50-task mean
    assert groups["easy"][6] == "21" and groups["easy"][9] == "88.2 ± 1.1"  # MP1 on the 34 tasks it reports
    # Seed 1 has one task only: the means are seed 0's, complete.
    mean = statistics.fmean(stat.values())
    assert groups["all"][3] == f"{mean:.1f}"
    assert f"the mean over all 50 tasks {mean:.1f} against DP3's 73.1" in markdown
    assert "at or above DP3 on 49 of the 50 tasks with a result (target: 34 of 50)" in markdown
    assert "Shortest of DP3: `basketball-v3` -38.0." in markdown
    # A task without a result yet: its row says so and the means turn partial.
    del record["runs"]["reach-v3"]["pfm_cfm"]
    record_json.write_text(json.dumps(record))
    cli.main([*argv, "--report-only", "--results-json", str(record_json), "--results", str(results_md)])
    markdown = results_md.read_text()
    assert "| easy | `reach-v3` | 0 | 100 | 0 | – | – |" in markdown
    assert "*" in table_rows(markdown, "all")[0][3] and "49 of 50 tasks" in table_rows(markdown, "all")[0][3]
    assert "not yet: 49 of the 50 tasks have a result" in markdown
    done = [t for t in MT50 if t != "reach-v3"]
    ours, theirs = statistics.fmean(stat[t] for t in done), statistics.fmean(dp3[t] for t in done)
    assert f"So far, on the 49 tasks with a result: {ours:.1f} against DP3's {theirs:.1f}" in markdown
