"""The budgets and the settings they resolve to: each suite's budgets, tasks and methods, the paper
preset read from configs/paper.json, the settings' JSON both ways, and the listing that
``pfm-benchmark`` without ``--budget`` prints instead of running."""

from __future__ import annotations

import dataclasses
import json
import pickle
from pathlib import Path

import pytest
from benchmark_helpers import REPOSITORY, settings_of

from lerobot_pointflowmatch.scripts import quickstart
from pfm_benchmark import budgets, cli, commands
from pfm_benchmark.budgets import BUDGETS, METHODS
from pfm_benchmark.settings import FINGERPRINT, Settings


def test_without_a_budget_it_lists_the_budgets_with_their_cost_and_runs_nothing(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.chdir(tmp_path)
    cli.main([])
    out = capsys.readouterr().out
    assert "runs nothing without --budget" in out
    for name, budget in BUDGETS.items():
        (line,) = [line for line in out.splitlines() if line.startswith(f"{name} ")]
        hours = budget.estimated_process_hours
        assert (f"{hours:g} process-hours" if hours is not None else "not measured") in line
        assert budget.description in out
    assert list(tmp_path.iterdir()) == []  # no run directory, no report


def test_each_budget_says_what_it_is_its_size_and_its_cost_as_data():
    """Descriptions say what a budget is; its cost is a field; measurements live in the docs."""
    for name, budget in BUDGETS.items():
        assert len(budget.description) <= 300, name
        assert "measured" not in budget.description and " min " not in budget.description, name
        gpu = "--device cuda" in budget.description
        assert (budget.estimated_process_hours is None) == gpu, name


def test_the_paper_budgets_take_every_field_of_configs_paper_json():
    """The paper preset is the file's: every policy field as a flag (n_action_steps=1 included),
    frame_stride 1 (our simulators record at about the paper's effective rate), its flow settings
    for the objectives that have them; Meta-World's paper budget keeps DP3's chunking."""
    preset = json.loads((REPOSITORY / "configs" / "paper.json").read_text())["policy"]
    flags = dict(flag.removeprefix("--policy.").split("=", 1) for flag in BUDGETS["paper"].pfm_flags)
    expected = {k: budgets.cli_value(v) for k, v in preset.items() if k not in ("type", "objective")}
    assert flags == expected | {"frame_stride": "1"}
    assert flags["n_action_steps"] == "1" and flags["horizon"] == "32" and flags["use_ema"] == "true"
    flow = {
        f"--policy.objective.{k}={budgets.cli_value(v)}"
        for k, v in preset["objective"].items()
        if k not in ("type", "prediction_type")
    }
    assert set(BUDGETS["paper"].objective_flags) == {"cfm", "cfm_so3"}  # DDIM keeps the paper's defaults
    assert all(set(f) == flow for f in BUDGETS["paper"].objective_flags.values())
    metaworld = dict(
        flag.removeprefix("--policy.").split("=", 1) for flag in BUDGETS["metaworld_paper"].pfm_flags
    )
    assert (metaworld["horizon"], metaworld["n_obs_steps"], metaworld["n_action_steps"]) == ("4", "2", "3")
    assert len(metaworld) == len(BUDGETS["metaworld_paper"].pfm_flags)  # no flag given twice
    assert metaworld["down_dims"] == expected["down_dims"]


def test_settings_round_trip_through_json_and_old_records_load():
    settings = settings_of("--suite", "metaworld", "--budget", "methods", "--seeds", "0", "2")
    data = json.loads(json.dumps(settings.to_json()))
    assert Settings.from_json(data) == settings
    assert data["seeds"] == [0, 2] and data["objective_flags"] == {}
    # A record written before a setting existed: the default stands for what the runs then did.
    old = {
        k: v
        for k, v in data.items()
        if k not in ("suite", "periodic_evals", "eval_batch_size", "periodic_methods")
    }
    loaded = Settings.from_json(old | {"a_setting_of_later_code": 1})
    assert (loaded.suite, loaded.periodic_evals, loaded.eval_batch_size, loaded.periodic_methods) == (
        "panda",
        0,
        1,
        None,
    )
    with pytest.raises(ValueError, match="not the settings"):
        Settings.from_json({"budget": "ci"})
    with pytest.raises(dataclasses.FrozenInstanceError):
        settings.steps = 1
    assert pickle.loads(pickle.dumps(settings)) == settings  # a job launcher ships it to its workers


def test_cpu_long_budget_is_the_main_jobs():
    """cpu_long trains and evaluates every method as the README's main job trains and evaluates
    PointFlowMatch, over 3 seeds, and otherwise matches the cpu preset."""
    main_job = quickstart.build_parser().parse_args([])
    long, cpu = BUDGETS["cpu_long"], BUDGETS["cpu"]
    assert (long.num_episodes, long.steps, long.batch_size, long.points, long.eval_episodes) == (
        main_job.num_episodes,
        main_job.steps,
        main_job.batch_size,
        main_job.points,
        main_job.eval_episodes,
    )
    assert (long.ks, long.diffusion_flags) == (cpu.ks, cpu.diffusion_flags)
    assert long.eval_episodes >= 50 and len(long.seeds) >= 3


def test_each_suite_has_its_budgets_tasks_and_methods():
    panda = settings_of("--budget", "ci")
    assert (panda.suite, panda.budget, panda.image_camera) == ("panda", "ci", "front")
    metaworld = settings_of("--suite", "metaworld", "--budget", "ci")
    assert (metaworld.suite, metaworld.budget) == ("metaworld", "metaworld_ci")
    assert metaworld.tasks == ("drawer-open-v3",) and metaworld.image_camera == "corner2"
    reports = {
        (suite, name): budgets.default_results(suite, name)
        for suite, name in [
            ("panda", "cpu_long"),
            ("panda", "ci"),
            ("metaworld", "metaworld"),
            ("metaworld", "metaworld_methods"),
        ]
    }
    assert reports == {
        ("panda", "cpu_long"): "docs/RESULTS.md",
        ("panda", "ci"): "docs/RESULTS_ci.md",
        ("metaworld", "metaworld"): "docs/RESULTS_metaworld.md",
        ("metaworld", "metaworld_methods"): "docs/RESULTS_metaworld_methods.md",
    }
    assert settings_of("--suite", "metaworld", "--budget", "metaworld", "--tasks", "push").tasks == (
        "push-v3",
    )
    # Meta-World's 4-D actions have no rotation: CFM on SO(3) is left out, or refused by name.
    assert "pfm_cfm" in metaworld.methods and "expert" in metaworld.methods
    assert not any("so3" in m for m in metaworld.methods) and "pfm_cfm_so3" in panda.methods
    # The methods study runs into the metaworld run's directory: the same trainings and evaluations.
    study = settings_of("--suite", "metaworld", "--budget", "methods")
    main_run = settings_of("--suite", "metaworld", "--budget", "metaworld")
    assert all(getattr(study, key) == getattr(main_run, key) for key in FINGERPRINT)
    assert set(study.tasks) < set(main_run.tasks) and len(study.tasks) >= 4
    assert {"pfm_ddim", "pfm_cfm_velocity", "pfm_ddim_sample", "diffusion_images"} <= set(study.methods)
    # A variant (flags of its own) runs only where a budget names it.
    x4, main_panda = settings_of("--budget", "cpu_long_x4"), settings_of("--budget", "cpu_long")
    assert "pfm_ddim_gripper1" in x4.methods
    assert not {"pfm_ddim_gripper1"} & {*panda.methods, *main_panda.methods, *study.methods}
    assert study.ks == (1, 2, 4, 8, 16)
    # The table trains 3x as long as the first budget run, and differs from it in nothing else.
    shorter = settings_of("--suite", "metaworld", "--budget", "1k")
    assert [k for k in FINGERPRINT if getattr(shorter, k) != getattr(main_run, k)] == ["steps"]
    assert main_run.steps == 3 * shorter.steps and shorter.tasks == main_run.tasks
    assert shorter.methods == main_run.methods == ("pfm_cfm", "random_actions", "expert")
    wide = settings_of("--suite", "metaworld", "--budget", "wide")
    assert [k for k in FINGERPRINT if getattr(wide, k) != getattr(shorter, k)] == ["pfm_flags"]
    assert set(wide.pfm_flags) - set(shorter.pfm_flags) == {"--policy.down_dims=[128,256,512]"}
    for argv, message in (
        (["--suite", "metaworld", "--budget", "cpu_long"], "no budget 'cpu_long' for the metaworld suite"),
        (
            ["--suite", "metaworld", "--budget", "metaworld", "--tasks", "open_drawer"],
            "Unknown Meta-World task",
        ),
        (
            ["--suite", "metaworld", "--budget", "ci", "--methods", "pfm_cfm_so3"],
            "does not apply to the metaworld",
        ),
        (
            ["--suite", "metaworld", "--budget", "ci", "--methods", "pfm_ddim_gripper1"],
            r"layout 'xyz:3, rot6d",
        ),
        (["--budget", "ci", "--tasks", "push"], "Unknown task 'push'"),
        (["--budget", "ci", "--eval-batch-size", "0"], "--eval-batch-size must be >= 1"),
        (["--budget", "ci", "--periodic-methods", "diffusion_images"], "not PointFlowMatch methods"),
    ):
        with pytest.raises(ValueError, match=message):
            settings_of(*argv)
    with pytest.raises(SystemExit) as exit_info:  # the CLI: a usage error, before anything is written
        cli.main(["--suite", "metaworld", "--budget", "cpu_long"])
    assert exit_info.value.code == 2


def test_periodic_evaluations_are_pointflowmatchs_and_set_its_checkpoints():
    settings = dataclasses.replace(settings_of("--budget", "ci"), steps=1000, periodic_evals=4)
    cfm, diffusion = METHODS["pfm_cfm"], METHODS["diffusion_images"]
    assert settings.periodic_steps(cfm) == [250, 500, 750, 1000]
    assert settings.periodic_steps(diffusion) == []  # DP3's statistic is for PointFlowMatch
    train = commands.train_command
    assert "--save_freq=250" in train(settings, cfm, "t", 0, Path("d"), Path("o"))
    assert "--save_freq=100" in train(settings, diffusion, "t", 0, Path("d"), Path("o"))  # to resume
    study = settings_of("--suite", "metaworld", "--budget", "methods")
    ddim = METHODS["pfm_ddim"]
    assert study.periodic_steps(cfm) == list(range(300, 3001, 300)) and study.periodic_steps(ddim) == []
    assert "--save_freq=300" in train(study, ddim, "t", 0, Path("d"), Path("o"))
    asked = settings_of("--suite", "metaworld", "--budget", "metaworld", "--periodic-methods", "pfm_ddim")
    assert asked.periodic_steps(ddim) != [] and asked.periodic_steps(cfm) == []
    assert [slot[0] for slot in study.expected_results(cfm)].count("periodic") == 10
    assert study.expected_results(METHODS["expert"]) == [("main",)]


def test_every_training_keeps_checkpoints_to_resume_from():
    """A training without periodic evaluations saves RESUME_CHECKPOINTS checkpoints to resume from
    (one with them, those)."""
    panda = settings_of("--budget", "cpu_long")
    metaworld = settings_of("--suite", "metaworld", "--budget", "metaworld")  # 10, every 300 of 3000 steps

    def save_freq(settings, method) -> int:
        flags = commands.train_command(settings, METHODS[method], "t", 0, Path("d"), Path("o"))
        (flag,) = [f for f in flags if "save_freq" in f]
        return int(flag.split("=")[1])

    assert save_freq(panda, "pfm_cfm") == save_freq(panda, "diffusion_images") == 100
    assert save_freq(metaworld, "pfm_cfm") == save_freq(metaworld, "diffusion_images") == 300


def test_the_image_baseline_trains_alike_on_every_lerobot_line():
    """LeRobot 0.6+ default diffusion to ImageNet weights (a download) and batch norm; the
    benchmark asks every line for random weights and group norm, 0.4.4's defaults."""
    command = commands.train_command(
        settings_of("--budget", "ci"), METHODS["diffusion_images"], "close_door", 0, Path("d"), Path("o")
    )
    assert (
        "--policy.pretrained_backbone_weights=null" in command and "--policy.use_group_norm=true" in command
    )


def test_the_gripper_weight_variant_changes_only_the_gripper_weight_of_ddim_noise():
    """pfm_ddim_gripper1 is DDIM / noise with the gripper weighed like xyz and rot6d."""
    from lerobot_pointflowmatch.geometry.layout import EE_LAYOUT, GRIPPER, ActionLayout

    settings = settings_of("--budget", "cpu_long_x4")
    variant = commands.train_command(settings, METHODS["pfm_ddim_gripper1"], "t", 0, Path("d"), Path("o"))
    base = commands.train_command(settings, METHODS["pfm_ddim"], "t", 0, Path("d"), Path("o"))
    (layout_flag,) = [flag for flag in variant if flag not in base]
    assert variant.index(layout_flag) > variant.index("--policy.objective.prediction_type=epsilon")
    assert set(base) <= set(variant)
    layout = ActionLayout.parse(layout_flag.split("=", 1)[1])
    weight_1 = tuple(dataclasses.replace(b, weight=1.0) if b.kind == GRIPPER else b for b in EE_LAYOUT.blocks)
    assert layout.blocks == weight_1 and layout.blocks != EE_LAYOUT.blocks


def test_velocity_and_noise_predictions_keep_several_inference_steps():
    """The presets' k = 1 is for the clean chunk; methods predicting velocities or noise train
    with k = 10 (their main evaluation's k) unless the budget sets k (the paper's 50)."""

    def k_flags(settings, method):
        flags = commands.train_command(settings, METHODS[method], "t", 0, Path("d"), Path("o"))
        return [f for f in flags if f.startswith("--policy.num_inference_steps=")]

    panda = settings_of("--budget", "cpu_long")
    assert k_flags(panda, "pfm_cfm") == [] and k_flags(panda, "pfm_ddim_sample") == []
    for method in ("pfm_cfm_velocity", "pfm_ddim", "pfm_cfm_so3_velocity", "pfm_ddim_gripper1"):
        assert k_flags(panda, method) == ["--policy.num_inference_steps=10"], method
    assert k_flags(settings_of("--budget", "paper"), "pfm_cfm_velocity") == [
        "--policy.num_inference_steps=50"
    ]
