"""What one ``pfm-benchmark`` invocation depends on: :class:`Settings`, a budget preset
(:mod:`~pfm_benchmark.budgets`) with the command line's overrides.

A record (:mod:`~pfm_benchmark.record`) and a run directory's ``benchmark.json`` keep the
settings as JSON (:meth:`Settings.to_json`); :meth:`Settings.from_json` reads them back, those of
records written before a field existed included (the field's default stands for it).
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from lerobot_pointflowmatch.cli import EVAL_SEED
from lerobot_pointflowmatch.envs.suites import Suite, get_suite
from pfm_benchmark.budgets import BUDGETS, METHODS, Method, budget_name

# What a record written before a field existed stands for, where the field has no default.
LEGACY_DEFAULTS = {"suite": "panda"}  # records from before the Meta-World suite are the Panda's


@dataclass(frozen=True)
class Settings:
    """Everything a benchmark's numbers depend on.

    Attributes:
        suite: the simulator suite of the tasks (``panda``, ``metaworld``).
        budget: the budget preset the other fields start from (:data:`~pfm_benchmark.budgets.BUDGETS`).
        tasks: the tasks, each recorded once and shared by every method.
        methods: the methods compared (:data:`~pfm_benchmark.budgets.METHODS`), in the report's order.
        seeds: the training seeds (``lerobot-train --seed``; a rollout's random generator).
        num_episodes: scripted-expert demos per task (``pfm-record``).
        steps: training steps of every method.
        batch_size: training batch of every method.
        eval_episodes: evaluation episodes per run and per k.
        ks: the inference steps of the k sweep of every PointFlowMatch method (empty: none).
        points: points per cloud.
        cameras: the cloud's cameras; None: the suite's default.
        image_camera: the camera of the image baseline's RGB image.
        image_size: that image's side, in pixels.
        episode_length: the evaluation's time limit in ticks (Meta-World: env steps); None: the task's.
        num_workers: lerobot-train's data-loader workers.
        threads: OMP_NUM_THREADS of every CLI (and the torch threads of the latency probe).
        device: ``--policy.device`` of training, evaluation and the latency probe.
        latency_repeats: timed policy calls per latency measurement (their median is reported).
        pfm_flags: lerobot-train flags of every PointFlowMatch training.
        objective_flags: lerobot-train flags of one objective's trainings, by objective name.
        diffusion_flags: lerobot-train flags of the image baseline (LeRobot's ``diffusion``).
        periodic_evals: checkpoints along each PointFlowMatch training evaluated for DP3's
            statistic (0: none).
        periodic_episodes: episodes of each periodic evaluation.
        periodic_methods: the methods whose trainings get periodic evaluations; None: every
            PointFlowMatch method.
        eval_seed: lerobot-eval's ``--seed``: episode i starts from ``eval_seed + i``.
        eval_batch_size: episodes each lerobot-eval runs side by side in one process.
        trainings_from: the run directory whose demos and checkpoints are evaluated instead of
            recording and training (``--trainings-from``); None: this run's own.
    """

    suite: str
    budget: str
    tasks: tuple[str, ...]
    methods: tuple[str, ...]
    seeds: tuple[int, ...]
    num_episodes: int
    steps: int
    batch_size: int
    eval_episodes: int
    ks: tuple[int, ...]
    points: int
    cameras: tuple[str, ...] | None
    image_camera: str
    image_size: int
    episode_length: int | None
    num_workers: int
    threads: int = 1
    device: str = "cpu"
    latency_repeats: int = 20
    pfm_flags: tuple[str, ...] = ()
    objective_flags: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    diffusion_flags: tuple[str, ...] = ()
    periodic_evals: int = 0
    periodic_episodes: int = 20
    periodic_methods: tuple[str, ...] | None = None
    eval_seed: int = EVAL_SEED
    eval_batch_size: int = 1
    trainings_from: str | None = None

    # ------------------------------------------------------------------------- JSON
    def to_json(self) -> dict:
        """The settings as a record keeps them: a JSON object of lists, numbers and strings."""
        out = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, tuple):
                value = list(value)
            elif isinstance(value, Mapping):
                value = {k: list(v) for k, v in value.items()}
            out[f.name] = value
        return out

    @classmethod
    def from_json(cls, data: Mapping) -> Settings:
        """The settings a record or a ``benchmark.json`` holds. A field missing there (the record
        was written before it existed) takes its default: what the runs then did. Keys this code
        does not know are left out.

        Raises:
            ValueError: a field without a default is missing (not a record's settings).
        """
        data = {**LEGACY_DEFAULTS, **data}
        known = {f.name: f for f in dataclasses.fields(cls)}
        absent = [
            name
            for name, f in known.items()
            if name not in data
            and f.default is dataclasses.MISSING
            and f.default_factory is dataclasses.MISSING
        ]
        if absent:
            raise ValueError(f"not the settings of a pfm-benchmark run: no {', '.join(absent)}")
        values = {}
        for name, value in data.items():
            if name not in known:
                continue
            if isinstance(value, list):
                value = tuple(value)
            elif name == "objective_flags":
                value = {k: tuple(v) for k, v in value.items()}
            values[name] = value
        return cls(**values)

    # ------------------------------------------------------------------------- derived
    @property
    def suite_object(self) -> Suite:
        return get_suite(self.suite)

    @property
    def trainings_dir(self) -> Path | None:
        """``--trainings-from``'s run directory (read only), None for this run's own."""
        return Path(self.trainings_from) if self.trainings_from else None

    def periodic_steps(self, method: Method) -> list[int]:
        """The training steps whose checkpoints make DP3's statistic: none for other methods than
        PointFlowMatch's, nor for those outside ``periodic_methods``."""
        chosen = self.periodic_methods
        if not self.periodic_evals or method.policy_type != "pointflowmatch":
            return []
        if chosen is not None and method.name not in chosen:
            return []
        every = max(1, self.steps // self.periodic_evals)
        return [every * i for i in range(1, self.periodic_evals + 1) if every * i <= self.steps]

    def expected_results(self, method: Method) -> list[tuple[str, ...]]:
        """Where a finished sub-run of ``method`` keeps its results in its record entry: ``("main",)``,
        ``("k", "2")``, ``("periodic", "300")``, ..."""
        slots = [("main",)]
        if method.rollout:
            return slots
        slots += [("k", str(k)) for k in (self.ks if method.k_sweep else ())]
        slots += [("periodic", str(at)) for at in self.periodic_steps(method)]
        return slots


# ----------------------------------------------------------------------------- from the command line
def resolve(args: argparse.Namespace) -> Settings:
    """The budget ``args.budget`` of ``args.suite`` with the command line's overrides.

    Raises:
        ValueError: a budget, task or method the suite does not have, or a bad override.
    """
    suite = get_suite(args.suite)
    name = budget_name(args.suite, args.budget)
    budget = BUDGETS[name]

    def pick(key: str, default):
        value = getattr(args, key, None)
        return default if value is None else value

    eval_batch_size = pick("eval_batch_size", budget.eval_batch_size)
    if eval_batch_size < 1:
        raise ValueError(f"--eval-batch-size must be >= 1, got {eval_batch_size}")
    return Settings(
        suite=args.suite,
        budget=name,
        tasks=tuple(suite.check_task(t) for t in pick("tasks", budget.tasks)),
        methods=tuple(suite_methods(suite, getattr(args, "methods", None), budget.methods)),
        seeds=tuple(pick("seeds", budget.seeds)),
        num_episodes=pick("num_episodes", budget.num_episodes),
        steps=pick("steps", budget.steps),
        batch_size=pick("batch_size", budget.batch_size),
        eval_episodes=pick("eval_episodes", budget.eval_episodes),
        ks=tuple(pick("ks", budget.ks)),
        points=pick("points", budget.points),
        cameras=tuple(budget.cameras) if budget.cameras else None,
        image_camera=suite.image_camera,
        image_size=budget.image_size,
        episode_length=pick("episode_length", budget.episode_length),
        num_workers=pick("num_workers", budget.num_workers),
        threads=pick("threads", 1),
        device=pick("device", "cpu"),
        latency_repeats=budget.latency_repeats,
        pfm_flags=tuple(budget.pfm_flags),
        objective_flags={name: tuple(flags) for name, flags in budget.objective_flags.items()},
        diffusion_flags=tuple(budget.diffusion_flags),
        periodic_evals=pick("periodic_evals", budget.periodic_evals),
        periodic_episodes=pick("periodic_episodes", budget.periodic_episodes),
        periodic_methods=periodic_methods(getattr(args, "periodic_methods", None), budget.periodic_methods),
        eval_seed=EVAL_SEED,
        eval_batch_size=eval_batch_size,
        trainings_from=str(args.trainings_from) if getattr(args, "trainings_from", None) else None,
    )


def suite_methods(suite: Suite, asked: list[str] | None, budget_methods: tuple[str, ...] | None) -> list[str]:
    """The methods of a run: those asked for (each must apply to the suite's actions), else the
    budget's, else every method that applies and is not a variant (a method with flags of its
    own runs where a budget or --methods names it). A method applies when its objective can
    flow the suite's action layout (the layout its action names declare: no cfm_so3 on
    Meta-World's 4-D actions) and its own layout, if it sets one, has the suite's blocks."""
    from lerobot_pointflowmatch.flows import objective_configs
    from lerobot_pointflowmatch.geometry.layout import ActionLayout

    layout = ActionLayout.from_names(suite.action_names)

    def shape(lay: ActionLayout) -> list[tuple]:
        return [(b.kind, b.width) for b in lay.blocks]

    def problems(name: str) -> list[str]:
        method = METHODS[name]
        if method.action_layout_spec is not None:
            own = ActionLayout.parse(method.action_layout_spec)
            if shape(own) != shape(layout):
                return [f"its action layout '{own}' does not fit the suite's actions ('{layout}')"]
        objective = method.objective
        return objective_configs()[objective]().layout_problems(layout) if objective else []

    if asked is not None:
        for name in asked:
            if problems(name):
                raise ValueError(
                    f"method {name} does not apply to the {suite.name} suite: {problems(name)[0]}"
                )
        return list(asked)
    every = [name for name, method in METHODS.items() if not method.policy_flags]
    return [name for name in (budget_methods or every) if not problems(name)]


def periodic_methods(
    asked: list[str] | None, budget_methods: tuple[str, ...] | None
) -> tuple[str, ...] | None:
    """``--periodic-methods`` (else the budget's): the PointFlowMatch methods that get periodic
    evaluations, None for all; a ValueError names a method that is not one."""
    chosen = asked if asked is not None else budget_methods
    if chosen is None:
        return None
    pointflowmatch = [name for name, m in METHODS.items() if m.policy_type == "pointflowmatch"]
    unknown = [name for name in chosen if name not in pointflowmatch]
    if unknown:
        raise ValueError(
            f"--periodic-methods {unknown}: not PointFlowMatch methods (those are {pointflowmatch})."
        )
    return tuple(chosen)


# ----------------------------------------------------------------------------- comparing runs
# The settings a finished sub-run depends on: a resumed benchmark must keep them.
TRAINING_FINGERPRINT = (
    "num_episodes",
    "steps",
    "batch_size",
    "points",
    "cameras",
    "image_size",
    "pfm_flags",
    "objective_flags",
    "diffusion_flags",
    "suite",
    "periodic_evals",
)
FINGERPRINT = (
    *TRAINING_FINGERPRINT,
    "eval_episodes",
    "episode_length",
    "eval_seed",
    "trainings_from",
    "periodic_episodes",
)


def budget_changes(before: Settings, settings: Settings, keys: tuple[str, ...]) -> str | None:
    """Which of ``keys`` the run of ``before`` had otherwise, in words, or None."""
    there, here = before.to_json(), settings.to_json()
    changed = [k for k in keys if there[k] != here[k]]
    if not changed:
        return None
    return "; ".join(_setting_change(k, there[k], here[k]) for k in changed)


def _setting_change(key: str, there, here) -> str:
    """One changed setting in words: a flag list by the flags only one side has."""
    lists = isinstance(there, list) and isinstance(here, list)
    if lists and all(str(f).startswith("--") for f in [*there, *here]):
        only = [f"`{f}` there only" for f in there if f not in here]
        only += [f"`{f}` here only" for f in here if f not in there]
        return f"{key}: {', '.join(only) or 'the same flags in another order'}"
    return f"{key}: {there} there, {here} here"
