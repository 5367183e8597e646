"""What ``pfm-benchmark`` compares and at what budget: the methods and the budget presets.

Every method trains on a task's one set of recorded demos with the same budget (demos,
steps, batch, seeds) and is evaluated on the same episodes; a budget's fields are each
overridable by a ``pfm-benchmark`` flag. A budget belongs to one suite
(:mod:`lerobot_pointflowmatch.envs.suites`): ``ci``, ``cpu``, ``cpu_long``, ``cpu_long_x4`` and
``paper`` are the Panda's, the ``metaworld*`` ones Meta-World's (``pfm-benchmark --suite
metaworld --budget ci`` finds ``metaworld_ci``). How each budget's cost was measured, and what
each found, is in docs/benchmark.md and the reports.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field, replace
from pathlib import Path

from lerobot_pointflowmatch.envs.metaworld.tasks import BENCHMARK_TASKS as METAWORLD_TASKS
from lerobot_pointflowmatch.flows import objective_configs

# The harness runs from a clone (``make setup`` installs it editable): the presets are the repository's.
REPOSITORY = Path(__file__).resolve().parents[2]
PAPER_PRESET = REPOSITORY / "configs" / "paper.json"
METAWORLD_PRESET = REPOSITORY / "configs" / "metaworld.json"

TASK_ORDER = ("open_drawer", "unplug_charger", "close_door", "open_box")


@dataclass(frozen=True)
class Method:
    """One row of the report: a policy trained (or a rollout without one) on every task."""

    name: str
    label: str
    policy_type: str
    objective: str | None = None  # PointFlowMatch's --policy.objective.type
    k_sweep: bool = False  # evaluate at every --ks too
    images: bool = False  # reads the RGB image instead of the cloud
    rollout: str | None = None  # no policy, no training: "random" actions (the chance level) or the "expert"
    prediction: str | None = None  # what the network predicts (--policy.objective.prediction_type)
    short_label: str | None = None  # the label without its input ("CFM / velocity"), where it names one
    policy_flags: tuple[str, ...] = ()  # more lerobot-train flags of its own (a variant of a method)

    @property
    def own_flags(self) -> tuple[str, ...]:
        """The method's own policy flags, after (so over) the budget's."""
        prediction = (f"--policy.objective.prediction_type={self.prediction}",) if self.prediction else ()
        return (*prediction, *self.policy_flags)

    @property
    def action_layout_spec(self) -> str | None:
        """The action layout its own flags train with (``--policy.action_layout``), or None: the
        dataset's. A suite whose actions that layout does not fit cannot run the method."""
        prefix = "--policy.action_layout="
        specs = [flag[len(prefix) :] for flag in self.policy_flags if flag.startswith(prefix)]
        return specs[-1] if specs else None


# What the network predicts is a benchmark axis of its own: each objective runs with the paper's
# parametrization and with the clean chunk. objective -> (paper's, clean chunk).
PARAMETRIZATIONS = {
    "cfm": ("velocity", "sample"),
    "ddim": ("epsilon", "sample"),
    "cfm_so3": ("velocity", "sample"),
}
PREDICTION_NAMES = {"velocity": "velocity", "sample": "clean chunk", "epsilon": "noise", "v_prediction": "v"}
OBJECTIVE_NAMES = {"cfm": "CFM", "ddim": "DDIM", "cfm_so3": "CFM on SO(3)"}
# The method names runs were stored under before the axis existed keep their meaning: the CPU
# preset's parametrization (CFM: clean chunk, DDIM: noise).
LEGACY_PREDICTIONS = {"cfm": "sample", "ddim": "epsilon", "cfm_so3": "sample"}


def objective_methods(objective: str) -> list[Method]:
    """The benchmark's methods for one registered objective: one per parametrization it has
    (an objective without a known pair joins as "points + <name>" with its defaults)."""
    name = OBJECTIVE_NAMES.get(objective, objective)
    if objective not in PARAMETRIZATIONS:
        return [Method(f"pfm_{objective}", f"points + {name}", "pointflowmatch", objective, k_sweep=True)]
    methods = []
    # The legacy name first: the report's main row stays where it was.
    for prediction in sorted(PARAMETRIZATIONS[objective], key=lambda p: p != LEGACY_PREDICTIONS[objective]):
        legacy = prediction == LEGACY_PREDICTIONS[objective]
        label = f"{name} / {PREDICTION_NAMES[prediction]}"
        methods.append(
            Method(
                f"pfm_{objective}" if legacy else f"pfm_{objective}_{prediction}",
                f"PointFlowMatch (points, {label})" if objective == "cfm" and legacy else f"points + {label}",
                "pointflowmatch",
                objective,
                k_sweep=True,
                prediction=prediction,
                short_label=label,
            )
        )
    return methods


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        *(method for objective in objective_configs() for method in objective_methods(objective)),
        # DDIM / noise with the gripper weighed like xyz and rot6d (the Panda's 10-D layout only).
        Method(
            "pfm_ddim_gripper1",
            "points + DDIM / noise, gripper loss weight 1 (the Panda's end effector)",
            "pointflowmatch",
            "ddim",
            prediction="epsilon",
            short_label="DDIM / noise, gripper weight 1",
            policy_flags=("--policy.action_layout=xyz:3, rot6d, gripper*1",),
        ),
        Method(
            "diffusion_images", "Diffusion Policy (images, LeRobot `diffusion`)", "diffusion", images=True
        ),
        Method("random_actions", "Random actions (chance level, no training)", "none", rollout="random"),
        Method("expert", "Scripted expert (the demos' source, no training)", "none", rollout="expert"),
    )
}


# ----------------------------------------------------------------------------- the paper preset
def cli_value(value) -> str:
    """A JSON value as LeRobot's command line takes it (``[64,128]``, ``true``, ``null``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, list):
        return "[" + ",".join(cli_value(v) for v in value) + "]"
    return str(value)


def paper_preset() -> dict:
    """The policy of PointFlowMatch's paper preset, ``configs/paper.json``."""
    return json.loads(PAPER_PRESET.read_text())["policy"]


# Our simulators record at about the paper's effective rate (20 Hz subsampled by 3), so its
# frame_stride of 3 becomes 1 (as in configs/tasks/*_paper.json).
PAPER_OVERRIDES = {"frame_stride": 1}


def paper_policy_flags(leave_out: tuple[str, ...] = ()) -> tuple[str, ...]:
    """Every field of the paper preset's policy as a lerobot-train flag (with
    :data:`PAPER_OVERRIDES`), but its type and objective (each method's own) and ``leave_out``."""
    policy = paper_preset() | PAPER_OVERRIDES
    skipped = ("type", "objective", *leave_out)
    return tuple(f"--policy.{key}={cli_value(value)}" for key, value in policy.items() if key not in skipped)


def paper_objective_flags() -> dict[str, tuple[str, ...]]:
    """The paper preset's objective settings, for every registered objective that has them all
    (the flows: CFM and CFM on SO(3); DDIM keeps its defaults, the paper's). What the network
    predicts (``prediction_type``) is each method's own, so it is left out."""
    settings = {k: v for k, v in paper_preset()["objective"].items() if k not in ("type", "prediction_type")}
    flags = tuple(f"--policy.objective.{key}={cli_value(value)}" for key, value in settings.items())
    return {
        name: flags
        for name, config in objective_configs().items()
        if set(settings) <= {f.name for f in dataclasses.fields(config)}
    }


def flag_names(flags: tuple[str, ...]) -> tuple[str, ...]:
    """``("--policy.horizon=4",)`` -> ``("horizon",)``."""
    return tuple(flag.split("=", 1)[0].removeprefix("--policy.") for flag in flags)


# ----------------------------------------------------------------------------- the Meta-World preset
# DP3's chunking: its protocol, so always on the command line (and in the report's flags), even
# where a config default agrees (n_obs_steps) and whatever the defaults become.
CHUNKING = ("horizon", "n_obs_steps", "n_action_steps")
# Set by the harness on every training (--policy.device, --policy.push_to_hub), or each method's own.
HARNESS_POLICY_FIELDS = ("type", "objective", "device", "push_to_hub")


def metaworld_preset() -> dict:
    """``configs/metaworld.json``: the lerobot-train config of the Meta-World table's PointFlowMatch
    (its ``policy``, ``steps``, ``batch_size``, ...)."""
    return json.loads(METAWORLD_PRESET.read_text())


def _plain(value):
    """A config value as JSON holds it (tuples as lists), to compare a file's with a default."""
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    return value


def _defaults(config_class: type) -> dict:
    """Each dataclass field's default value (a factory's made once)."""
    out = {}
    for f in dataclasses.fields(config_class):
        if f.default is not dataclasses.MISSING:
            out[f.name] = f.default
        elif f.default_factory is not dataclasses.MISSING:
            out[f.name] = f.default_factory()
    return out


def preset_policy_flags(policy: dict) -> tuple[str, ...]:
    """A preset's ``policy`` as the harness's lerobot-train flags, in the file's order: the
    chunking (:data:`CHUNKING`) always, every other field where it differs from
    ``PointFlowMatchConfig``'s default (a field at its default needs no flag, and the records'
    flags stay those of the runs made before the preset was a file); never the fields of
    :data:`HARNESS_POLICY_FIELDS`. A field the config lacks raises a ValueError."""
    from lerobot_pointflowmatch.policy.configuration_pointflowmatch import PointFlowMatchConfig

    defaults = _defaults(PointFlowMatchConfig)
    unknown = sorted(set(policy) - set(defaults) - set(HARNESS_POLICY_FIELDS))
    if unknown:
        raise ValueError(f"the preset sets {unknown}, which PointFlowMatchConfig does not have")
    return tuple(
        f"--policy.{key}={cli_value(value)}"
        for key, value in policy.items()
        if key not in HARNESS_POLICY_FIELDS and (key in CHUNKING or _plain(value) != _plain(defaults[key]))
    )


def preset_objective_flags(policy: dict) -> dict[str, tuple[str, ...]]:
    """A preset's objective settings that differ from its objective's defaults, as flags for every
    registered objective that has them all (as :func:`paper_objective_flags`); its type and
    what the network predicts are each method's own, so left out. Empty where none differ."""
    objective = dict(policy.get("objective", {}))
    name = objective.pop("type", "cfm")
    objective.pop("prediction_type", None)
    defaults = _defaults(objective_configs()[name])
    settings = {k: v for k, v in objective.items() if k not in defaults or _plain(v) != _plain(defaults[k])}
    if not settings:
        return {}
    flags = tuple(f"--policy.objective.{key}={cli_value(value)}" for key, value in settings.items())
    return {
        other: flags
        for other, config in objective_configs().items()
        if set(settings) <= {f.name for f in dataclasses.fields(config)}
    }


# ----------------------------------------------------------------------------- budgets
@dataclass(frozen=True)
class Budget:
    """A preset of :class:`~pfm_benchmark.settings.Settings`: what a run trains and evaluates.

    ``description`` says what the budget is for; ``estimated_process_hours`` what it costs on the
    machine it was made for (process-hours of a 2-core CPU shared by two processes; None: not
    measured, e.g. a GPU budget). How each estimate was made: docs/benchmark.md.
    """

    description: str
    tasks: tuple[str, ...]
    seeds: tuple[int, ...]
    num_episodes: int
    steps: int
    batch_size: int
    eval_episodes: int
    ks: tuple[int, ...]
    points: int
    cameras: tuple[str, ...] | None  # the cloud's cameras; None: the suite's default
    image_size: int
    episode_length: int | None  # evaluation time limit in ticks; None: the task's own
    num_workers: int
    latency_repeats: int
    estimated_process_hours: float | None = None
    pfm_flags: tuple[str, ...] = ()
    diffusion_flags: tuple[str, ...] = ()
    # Flags of one objective only (--policy.objective.*), by objective name.
    objective_flags: dict[str, tuple[str, ...]] = field(default_factory=dict)
    suite: str = "panda"
    methods: tuple[str, ...] | None = None  # the default --methods; None: every method
    # DP3's statistic (the mean of the 5 best of its periodic evaluations during training): this
    # many evenly spaced checkpoints of each PointFlowMatch training are evaluated on
    # periodic_episodes episodes (DP3: 20), beside the final checkpoint's evaluation; 0: none.
    periodic_evals: int = 0
    periodic_episodes: int = 20
    # Whose trainings get them: None, every PointFlowMatch method; else these methods only.
    periodic_methods: tuple[str, ...] | None = None
    # Episodes each lerobot-eval runs side by side in one process (a SyncVectorEnv: one policy
    # call acts in all); the same episodes and seeds as one at a time.
    eval_batch_size: int = 1


BUDGETS: dict[str, Budget] = {
    "ci": Budget(
        description="smoke test of the pipeline: a few training steps, two evaluation episodes of 10 "
        "ticks; the success rates mean nothing",
        tasks=("close_door",),
        seeds=(0,),
        num_episodes=2,
        steps=3,
        batch_size=2,
        eval_episodes=2,
        ks=(1, 2),
        points=64,
        cameras=("front",),
        image_size=64,
        episode_length=10,
        num_workers=0,
        latency_repeats=3,
        estimated_process_hours=0.1,
        pfm_flags=("--policy.horizon=8",),
        diffusion_flags=("--policy.down_dims=[32,64,128]", "--policy.horizon=8", "--policy.n_action_steps=4"),
    ),
    "cpu": Budget(
        description="a small budget for a 2-core CPU: 20 demos, 500 steps at batch 16, 10 evaluation "
        "episodes",
        tasks=TASK_ORDER,
        seeds=(0, 1, 2),
        num_episodes=20,
        steps=500,
        batch_size=16,
        eval_episodes=10,
        ks=(1, 2, 4, 8, 16),
        points=256,
        cameras=None,
        image_size=96,
        episode_length=None,
        num_workers=1,
        latency_repeats=20,
        estimated_process_hours=6,
        # The CPU preset (the config defaults); LeRobot's diffusion with the same U-Net widths, a
        # warm-up that fits 500 steps and Diffusion Policy's 84 px random crop of a 96 px image.
        diffusion_flags=(
            "--policy.down_dims=[32,64,128]",
            "--policy.scheduler_warmup_steps=100",
            "--policy.crop_shape=[84,84]",
        ),
    ),
    "paper": Budget(
        description="paper-like, for GPUs (--device cuda): 100 demos, 4096 points, PointFlowMatch's "
        "paper preset (configs/paper.json), batch 128 for about 1500 epochs, LeRobot's default "
        "diffusion (paper-size U-Net), 100 evaluation episodes",
        tasks=TASK_ORDER,
        seeds=(0, 1, 2),
        num_episodes=100,
        steps=40_000,
        batch_size=128,
        eval_episodes=100,
        ks=(1, 2, 4, 8, 16),
        points=4096,
        cameras=None,
        image_size=96,
        episode_length=None,
        num_workers=8,
        latency_repeats=50,
        pfm_flags=paper_policy_flags(),
        objective_flags=paper_objective_flags(),
        diffusion_flags=("--policy.crop_shape=[84,84]",),
    ),
}
# The main job's budget for every method; otherwise the cpu preset.
BUDGETS["cpu_long"] = replace(
    BUDGETS["cpu"],
    description="the main job's budget (50 demos, 1000 steps at batch 32) for every method and "
    "parametrization, 50 evaluation episodes per run and per k; one process per seed into one "
    "--output-dir, continued with --resume",
    num_episodes=50,
    steps=1000,
    batch_size=32,
    eval_episodes=50,
    estimated_process_hours=40,
)
# Whether the paper's parametrizations and the SO(3) flow trail CFM / clean chunk for lack of
# training: the same, 4x longer, on two tasks.
BUDGETS["cpu_long_x4"] = replace(
    BUDGETS["cpu_long"],
    description="cpu_long trained 4x longer (4000 steps, the cosine schedule stretched with it) on "
    "open_drawer and close_door, for CFM / clean chunk and the methods that trail it, at their "
    "preset k, and DDIM / noise with the gripper's loss weight 1",
    tasks=("open_drawer", "close_door"),
    steps=4000,
    ks=(),
    estimated_process_hours=14,
    # CFM on SO(3) under both parametrizations: the paper's claim (c) pairs the velocity ones.
    methods=(
        "pfm_cfm",
        "pfm_cfm_velocity",
        "pfm_ddim",
        "pfm_cfm_so3",
        "pfm_cfm_so3_velocity",
        "pfm_ddim_gripper1",
        "random_actions",
    ),
)


# Meta-World as DP3 runs it (Ze et al., 2024): 10 demos, DP3's cloud (corner2, 512 points), horizon
# 4 with 2 observations and 3 executed actions, 200-step episodes. DP3 trains 3000 epochs at batch
# 128 on a GPU; these are the CPU's budgets. PointFlowMatch's policy and the table's training are
# configs/metaworld.json's (the one home of the preset; configs/README.md says how it was chosen).
METAWORLD_RUN = metaworld_preset()
METAWORLD_POLICY_FLAGS = preset_policy_flags(METAWORLD_RUN["policy"])
METAWORLD_OBJECTIVE_FLAGS = preset_objective_flags(METAWORLD_RUN["policy"])
METAWORLD_CHUNKING_FLAGS = tuple(f for f in METAWORLD_POLICY_FLAGS if flag_names((f,))[0] in CHUNKING)
# LeRobot's diffusion on the corner2 image with the same chunking, DP3's image baseline's; two
# U-Net levels, since LeRobot asks the horizon to be a multiple of 2 ** len(down_dims).
METAWORLD_DIFFUSION_FLAGS = (
    "--policy.down_dims=[64,128]",
    *METAWORLD_CHUNKING_FLAGS,
    "--policy.crop_shape=[84,84]",
)
BUDGETS["metaworld_ci"] = replace(
    BUDGETS["ci"],
    description="smoke test of the Meta-World pipeline: a few training steps, two evaluation episodes "
    "of 10 steps; the success rates mean nothing",
    suite="metaworld",
    tasks=("drawer-open-v3",),
    cameras=None,
    pfm_flags=METAWORLD_POLICY_FLAGS,
    diffusion_flags=tuple(f for f in METAWORLD_DIFFUSION_FLAGS if "crop_shape" not in f),  # 64 px images
    periodic_evals=2,
    periodic_episodes=1,
    eval_batch_size=10,
    estimated_process_hours=0.2,
)
BUDGETS["metaworld_1k"] = Budget(
    description="DP3's 12 tasks for PointFlowMatch (CFM) at 1000 steps, batch 32: 10 demos, 512 "
    "points, 50 evaluation episodes, 10 periodic evaluations of 10 episodes for DP3's statistic, no "
    "k sweep",
    suite="metaworld",
    tasks=METAWORLD_TASKS,
    seeds=(0, 1, 2),
    num_episodes=10,
    steps=1000,
    batch_size=32,
    eval_episodes=50,
    ks=(),
    points=512,
    cameras=None,
    image_size=96,
    episode_length=None,
    num_workers=1,
    latency_repeats=20,
    estimated_process_hours=16,
    pfm_flags=METAWORLD_POLICY_FLAGS,
    diffusion_flags=METAWORLD_DIFFUSION_FLAGS,
    methods=("pfm_cfm", "random_actions", "expert"),
    periodic_evals=10,
    periodic_episodes=10,
    eval_batch_size=10,
)
# The table (pfm-benchmark --suite metaworld): the 1000 steps trained 3x longer, as the preset says.
BUDGETS["metaworld"] = replace(
    BUDGETS["metaworld_1k"],
    description="the table: DP3's 12 tasks for PointFlowMatch (CFM) on a 2-core CPU, 10 demos, 512 "
    f"points, {METAWORLD_RUN['steps']} steps at batch {METAWORLD_RUN['batch_size']}, 50 evaluation "
    "episodes, 10 periodic evaluations of 10 episodes for DP3's statistic; the other methods and the k "
    "sweep: --budget methods",
    steps=METAWORLD_RUN["steps"],
    batch_size=METAWORLD_RUN["batch_size"],
    num_workers=METAWORLD_RUN["num_workers"],
    pfm_flags=METAWORLD_POLICY_FLAGS,
    objective_flags=METAWORLD_OBJECTIVE_FLAGS,
    estimated_process_hours=24,
)
# The methods study: the table's trainings on one task of each difficulty group, into the table's
# --output-dir (--resume), whose CFM trainings it re-uses; its report is
# docs/RESULTS_metaworld_methods.md (default_results).
BUDGETS["metaworld_methods"] = replace(
    BUDGETS["metaworld"],
    description="the metaworld budget for every method and parametrization on drawer-open (easy), "
    "hammer (medium), assembly and push (hard), k swept 1 to 16; run into the metaworld run's "
    "--output-dir with --resume, which re-uses its CFM trainings",
    tasks=("drawer-open-v3", "hammer-v3", "assembly-v3", "push-v3"),
    ks=(1, 2, 4, 8, 16),
    methods=None,
    periodic_methods=("pfm_cfm",),
    estimated_process_hours=70,
)
# Whether the tasks 1000 steps fall short on lack capacity rather than training: a 4x wider U-Net.
WIDE_UNET_FLAGS = ("--policy.down_dims=[128,256,512]",)
BUDGETS["metaworld_wide"] = replace(
    BUDGETS["metaworld_1k"],
    description="the metaworld_1k budget with a 4x wider U-Net (down_dims 128, 256, 512: 34 M "
    "parameters against 2.9 M), less training compute than the metaworld budget's 3000 steps",
    pfm_flags=(*METAWORLD_POLICY_FLAGS, *WIDE_UNET_FLAGS),
    methods=("pfm_cfm", "random_actions"),
    estimated_process_hours=20,
)
BUDGETS["metaworld_paper"] = replace(
    BUDGETS["metaworld"],
    description="DP3's budget (batch 128 for about 3000 epochs of 10 demos) with PointFlowMatch's "
    "paper preset (configs/paper.json) and DP3's chunking, for GPUs (--device cuda)",
    steps=30_000,
    batch_size=128,
    num_workers=8,
    latency_repeats=50,
    pfm_flags=(
        *paper_policy_flags(leave_out=flag_names(METAWORLD_CHUNKING_FLAGS)),
        *METAWORLD_CHUNKING_FLAGS,
    ),
    objective_flags=paper_objective_flags(),
    diffusion_flags=(
        "--policy.down_dims=[512,1024]",
        *METAWORLD_CHUNKING_FLAGS,
        "--policy.crop_shape=[84,84]",
    ),
    ks=(1, 2, 4, 8, 16),
    methods=None,
    periodic_evals=15,
    periodic_episodes=20,
    estimated_process_hours=None,
)
DEFAULT_BUDGET = {"panda": "cpu_long", "metaworld": "metaworld"}
DEFAULT_RESULTS = {"panda": "docs/RESULTS.md", "metaworld": "docs/RESULTS_metaworld.md"}


def default_results(suite: str, budget: str) -> str:
    """The report a run of ``budget`` writes without ``--results``: the suite's report for its
    default budget, ``docs/RESULTS_<budget>.md`` for any other (never over the suite's report)."""
    return DEFAULT_RESULTS[suite] if budget == DEFAULT_BUDGET[suite] else f"docs/RESULTS_{budget}.md"


def budget_name(suite: str, name: str | None) -> str:
    """The budget ``--budget name`` means in ``suite`` (None: the suite's default; ``ci`` in
    metaworld: ``metaworld_ci``); a ValueError names the suite's budgets."""
    if name is None:
        return DEFAULT_BUDGET[suite]
    for candidate in (name, f"{suite}_{name}"):
        if candidate in BUDGETS and BUDGETS[candidate].suite == suite:
            return candidate
    known = sorted(n for n, b in BUDGETS.items() if b.suite == suite)
    raise ValueError(f"no budget {name!r} for the {suite} suite; its budgets are {known}.")


def budget_listing() -> list[str]:
    """The budgets as a table: name, suite, size (tasks x seeds, methods), training, estimated
    cost and the report a run writes, each with its description under it."""
    rows = [("budget", "suite", "tasks x seeds, methods", "training", "estimated cost", "report")]
    descriptions = [""]
    for name, b in BUDGETS.items():
        methods = f"{len(b.methods)} methods" if b.methods else "every method"
        hours = b.estimated_process_hours
        cost = f"{hours:g} process-hours" if hours is not None else "not measured"
        size = f"{len(b.tasks)} x {len(b.seeds)}, {methods}"
        training = f"{b.steps} steps x {b.batch_size}"
        rows.append((name, b.suite, size, training, cost, default_results(b.suite, name)))
        descriptions.append(b.description)
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines = []
    for row, description in zip(rows, descriptions, strict=True):
        lines.append("  ".join(cell.ljust(width) for cell, width in zip(row, widths, strict=True)).rstrip())
        if description:
            lines.append(f"    {description}")
    return lines
