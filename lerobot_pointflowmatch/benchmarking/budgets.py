"""What ``pfm-benchmark`` compares and at what budget: the methods and the budget presets.

Every method trains on a task's one set of recorded demos with the same budget (demos,
steps, batch, seeds) and is evaluated on the same episodes; a budget's fields are each
overridable by a ``pfm-benchmark`` flag. A budget belongs to one suite
(:mod:`~lerobot_pointflowmatch.envs.suites`): ``ci``, ``cpu``, ``cpu_long`` and ``paper`` are the
Panda's; ``metaworld_ci``, ``metaworld`` (the table), ``metaworld_methods``, ``metaworld_1k``,
``metaworld_wide`` and ``metaworld_paper`` Meta-World's (``pfm-benchmark --suite metaworld
--budget ci`` finds ``metaworld_ci``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from lerobot_pointflowmatch.envs.metaworld.tasks import BENCHMARK_TASKS as METAWORLD_TASKS
from lerobot_pointflowmatch.flows import objective_configs

TASK_ORDER = ("open_drawer", "unplug_charger", "close_door", "open_box")


@dataclass(frozen=True)
class Method:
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
# parametrization and with the clean chunk (issue: at the main job's budget it decides the
# result more than flow vs diffusion does). objective -> (paper's, clean chunk).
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
        # Whether DDIM / noise fails on open_drawer for want of the gripper: under the paper's
        # 10 : 10 : 1 weights its gripper loss stays at 1.0, what predicting zero noise scores
        # (cpu_long_x4). The Panda's layout only (10-D end effector).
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

# PointFlowMatch's paper preset (configs/paper.json, frame_stride 1 as configs/tasks/*_paper.json:
# the simulator records at 10 Hz, close to the paper's effective rate).
PFM_PAPER_FLAGS = [
    "--policy.horizon=32",
    "--policy.pointnet_point_dims=[64,128,1024]",
    "--policy.pointnet_head_dims=[512,256]",
    "--policy.pointnet_norm=batch",
    "--policy.down_dims=[256,512,1024]",
    "--policy.time_embed_dim=256",
    "--policy.num_inference_steps=50",
    "--policy.optimizer_lr=3e-5",
    "--policy.optimizer_weight_decay=1e-6",
    "--policy.scheduler_warmup_steps=5000",
    "--policy.ema_half_life_steps=1000",
]
# ... and its flow objectives' settings (DDIM keeps its defaults, the paper's; what the network
# predicts is each method's own, see PARAMETRIZATIONS).
PAPER_FLOW_FLAGS = (
    "--policy.objective.integration_schedule=exponential",
    "--policy.objective.schedule_decay=4.0",
    "--policy.objective.time_scale=20.0",
)


@dataclass(frozen=True)
class Budget:
    description: str
    tasks: tuple[str, ...]
    seeds: tuple[int, ...]
    num_episodes: int
    steps: int
    batch_size: int
    eval_episodes: int
    ks: tuple[int, ...]
    points: int
    cameras: tuple[str, ...] | None  # the cloud's cameras; None: the simulator's four
    image_size: int
    episode_length: int | None  # evaluation time limit in ticks; None: the task's own
    num_workers: int
    latency_repeats: int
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
    # Whose trainings get them: None, every PointFlowMatch method; else these methods only (the
    # methods study compares final checkpoints, and skipping the others' periodic evaluations
    # saves 30 of them per task and seed).
    periodic_methods: tuple[str, ...] | None = None
    # Episodes each lerobot-eval runs side by side in one process (a SyncVectorEnv: one policy
    # call acts in all). Same episodes and seeds as one at a time. Meta-World, which calls the
    # policy every 3 steps, evaluates in half the time with 10; the Panda (every 8 steps, four
    # cameras) gains nothing, since finished episodes keep stepping until their batch is done.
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
        pfm_flags=("--policy.horizon=8",),
        diffusion_flags=("--policy.down_dims=[32,64,128]", "--policy.horizon=8", "--policy.n_action_steps=4"),
    ),
    "cpu": Budget(
        description="what a 2-core CPU runs in about 4 to 5 hours (measured: 4 tasks x 2 seeds in "
        "2.3 h as two processes, one per seed, sharing the 2 cores; about 17 min per task and seed "
        "for the four methods and the chance level)",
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
        # The CPU preset (the config defaults); LeRobot's diffusion with the same U-Net widths, a
        # warm-up that fits 500 steps and Diffusion Policy's 84 px random crop of a 96 px image.
        diffusion_flags=(
            "--policy.down_dims=[32,64,128]",
            "--policy.scheduler_warmup_steps=100",
            "--policy.crop_shape=[84,84]",
        ),
    ),
    "paper": Budget(
        description="paper-like: 100 demos, 4096 points, PointFlowMatch's paper preset, batch 128 for "
        "about 1500 epochs, LeRobot's default diffusion (paper-size U-Net), 100 evaluation episodes; "
        "for GPUs (--device cuda)",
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
        pfm_flags=tuple(PFM_PAPER_FLAGS),
        objective_flags={"cfm": PAPER_FLOW_FLAGS, "cfm_so3": PAPER_FLOW_FLAGS},
        diffusion_flags=("--policy.crop_shape=[84,84]",),
    ),
}


# The main job's budget for every method; otherwise the cpu preset.
BUDGETS["cpu_long"] = replace(
    BUDGETS["cpu"],
    description="the main job's budget (50 demos, 1000 steps at batch 32, where PointFlowMatch "
    "reaches 98 % on the hardened open_drawer) for every method and parametrization, 3 seeds, 50 "
    "evaluation episodes per run and per k; on a 2-core CPU this spans several sessions (measured "
    "on LeRobot 0.7.1 with two processes side by side: PointFlowMatch trainings about 9 min, "
    "50-episode evaluations about 2 min, the image diffusion's training 60 min; so about 3.3 h per "
    "task and seed, 40 process-hours for 4 tasks x 3 seeds; run one process per seed into one "
    "--output-dir and continue with --resume)",
    seeds=(0, 1, 2),
    num_episodes=50,
    steps=1000,
    batch_size=32,
    eval_episodes=50,
)

# Whether the paper's parametrizations and the SO(3) flow trail CFM / clean chunk for lack of
# training (issue: they sit near chance at 1000 steps): the same, 4x longer, on two tasks.
BUDGETS["cpu_long_x4"] = replace(
    BUDGETS["cpu_long"],
    description="cpu_long trained 4x longer (4000 steps at batch 32, the cosine schedule stretched "
    "with it) on open_drawer and close_door, for CFM / clean chunk and the methods that trail it "
    "there, evaluated at their preset k on 50 episodes x 3 seeds, no k sweep (estimated from "
    "cpu_long's record: its trainings took a median 5.6 min with two processes side by side, so "
    "about 24 min per training and evaluation here, 12 process-hours for 2 tasks x 3 seeds x 5 "
    "methods on 2 cores), and DDIM / noise with the gripper's loss weight raised to 1 (added after "
    "the first 5 methods ran: 6 trainings more)",
    tasks=("open_drawer", "close_door"),
    steps=4000,
    ks=(),
    # CFM on SO(3) under both parametrizations: the paper's claim (c) pairs the velocity ones.
    methods=(
        "pfm_cfm",
        "pfm_cfm_velocity",
        "pfm_ddim",
        "pfm_cfm_so3",
        "pfm_cfm_so3_velocity",
        # Whether DDIM / noise's open_drawer failure is the gripper's small loss weight; on
        # close_door too, where its gripper never moves, to show the weight costs nothing there.
        "pfm_ddim_gripper1",
        "random_actions",
    ),
)


# Meta-World as DP3 runs it (Ze et al., 2024; shared/design/metaworld-facts.md): 10 demos, DP3's
# cloud (corner2, 512 points), horizon 4 with 2 observations and 3 executed actions, 200-step
# episodes. DP3 trains 3000 epochs at batch 128 on a GPU; these are the CPU's budgets.
METAWORLD_POLICY_FLAGS = ("--policy.horizon=4", "--policy.n_obs_steps=2", "--policy.n_action_steps=3")
# LeRobot's diffusion on the corner2 image with the same chunking, DP3's image baseline's; two
# U-Net levels, since LeRobot asks the horizon to be a multiple of 2 ** len(down_dims).
METAWORLD_DIFFUSION_FLAGS = (
    "--policy.down_dims=[64,128]",
    "--policy.horizon=4",
    "--policy.n_obs_steps=2",
    "--policy.n_action_steps=3",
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
)
# The 1000-step budget, the first one run (seed 0 on the 12 tasks: DP3's statistic 64.7 against
# DP3's 85.4, the periodic success still rising at the last step on the tasks it falls short on).
BUDGETS["metaworld_1k"] = Budget(
    description="DP3's 12 tasks x 3 seeds for PointFlowMatch (CFM), 1000 steps at batch 32: 10 demos, "
    "512 points, 50 evaluation episodes, 10 periodic evaluations of 10 episodes for DP3's statistic, "
    "no k sweep (measured with another job on the second core: 10 min of training, 5 min for 50 "
    "episodes of a task it solves and up to 13 min of one it fails, about 1 min per periodic "
    "evaluation; 20 to 35 min per task and seed, so about 8 h as two processes, one per seed)",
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
    pfm_flags=METAWORLD_POLICY_FLAGS,
    diffusion_flags=METAWORLD_DIFFUSION_FLAGS,
    methods=("pfm_cfm", "random_actions", "expert"),
    periodic_evals=10,
    periodic_episodes=10,
    eval_batch_size=10,
)
# The table (pfm-benchmark --suite metaworld): 1000 steps trained 3x longer, the cosine schedule
# stretched with it (seed 0 on the 12 tasks: DP3's statistic 84.0 against 85.4, at or above DP3 on
# 8 of them).
BUDGETS["metaworld"] = replace(
    BUDGETS["metaworld_1k"],
    description="DP3's 12 tasks x 3 seeds for PointFlowMatch (CFM) on a 2-core CPU: 10 demos, 512 "
    "points, 3000 steps at batch 32 (about 110 epochs of 10 demos), 50 evaluation episodes, 10 "
    "periodic evaluations of 10 episodes over the 3000 steps for DP3's statistic, no k sweep "
    "(measured for seed 0 with another job on the second core: 17 to 33 min of training and 7 to "
    "30 min of evaluations, 30 to 63 min per task and seed, median 38, so about 8 h a seed and 12 h "
    "for 12 tasks x 3 seeds as two processes, one per seed); the other methods and the k sweep: "
    "--budget methods",
    steps=3000,
)
# The methods study (issue: DDIM, the image baseline and every parametrization on at least 4
# tasks, k swept for each): the table's trainings on one task of each difficulty group from easy
# to hard, into the table's --output-dir (--resume), whose CFM trainings it re-uses; its report
# is docs/RESULTS_metaworld_methods.md (default_results).
BUDGETS["metaworld_methods"] = replace(
    BUDGETS["metaworld"],
    description="the metaworld budget for every method and parametrization on drawer-open (easy), "
    "hammer (medium), assembly and push (hard), k swept 1 to 16 for each PointFlowMatch objective "
    "and parametrization, 3 seeds x 50 episodes; run into the metaworld run's --output-dir with "
    "--resume, which re-uses its CFM trainings (estimated on 2 cores: 3 new PointFlowMatch "
    "trainings of about 25 min, LeRobot's diffusion on the image at 3 to 4 s a step (measured on "
    "the Panda), so 2.5 to 3 h, and 23 evaluations of 2 to 6 min per task and seed, periodic "
    "evaluations for the CFM trainings only: about 6 h per task and seed, 70 h for 4 tasks x 3 "
    "seeds as one process, 35 h as two; run the image baseline on one seed first)",
    tasks=("drawer-open-v3", "hammer-v3", "assembly-v3", "push-v3"),
    ks=(1, 2, 4, 8, 16),
    methods=None,
    periodic_methods=("pfm_cfm",),
)
# Whether the short-fall tasks lack capacity rather than training (coffee-pull: periodic success
# flat at 30 to 60 % from step 300 to 3000 under the metaworld budget, final 54 % against DP3's
# 87): 1000 steps with a 4x wider U-Net, less training compute than the metaworld budget's 3000.
WIDE_UNET_FLAGS = ("--policy.down_dims=[128,256,512]",)
BUDGETS["metaworld_wide"] = replace(
    BUDGETS["metaworld_1k"],
    description="the metaworld_1k budget (1000 steps at batch 32) with a 4x wider U-Net (down_dims "
    "128, 256, 512: 34 M parameters against 2.9 M), less training compute than the metaworld "
    "budget's 3000 steps (measured with another job on the second core: 0.87 s against 0.45 s a "
    "training step, 12 to 14 min a training against 17 to 33; a policy call 114 to 140 ms against "
    "38 to 85), whether the tasks 1000 steps fall short on lack capacity or training",
    pfm_flags=(*METAWORLD_POLICY_FLAGS, *WIDE_UNET_FLAGS),
    methods=("pfm_cfm", "random_actions"),
)
BUDGETS["metaworld_paper"] = replace(
    BUDGETS["metaworld"],
    description="DP3's budget (batch 128 for about 3000 epochs of 10 demos) with PointFlowMatch's "
    "paper preset; for GPUs (--device cuda)",
    steps=30_000,
    batch_size=128,
    num_workers=8,
    latency_repeats=50,
    pfm_flags=(
        *(f for f in PFM_PAPER_FLAGS if not f.startswith("--policy.horizon=")),
        *METAWORLD_POLICY_FLAGS,
    ),
    objective_flags={"cfm": PAPER_FLOW_FLAGS, "cfm_so3": PAPER_FLOW_FLAGS},
    diffusion_flags=(
        "--policy.down_dims=[512,1024]",
        "--policy.horizon=4",
        "--policy.n_obs_steps=2",
        "--policy.n_action_steps=3",
        "--policy.crop_shape=[84,84]",
    ),
    ks=(1, 2, 4, 8, 16),
    methods=None,
    periodic_evals=15,
    periodic_episodes=20,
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
