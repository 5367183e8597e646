"""Latency of one policy call as a robot makes it: raw observation -> pre-processor -> policy
-> post-processor, batch 1, for PointFlowMatch beside LeRobot's ``diffusion`` policy.

    python benchmarks/bench_latency.py                                    # every row, 1 and 2 threads
    python benchmarks/bench_latency.py --calls 60 --json /tmp/latency.json
    python benchmarks/bench_latency.py --configs pfm_metaworld_k1 diffusion_dp3 --threads 1
    python benchmarks/bench_latency.py --quick --configs pfm_cpu_k1 --threads 1  # smoke test
    python benchmarks/bench_latency.py --list                             # the rows and what they are

Rows (``--configs``; ``--list`` prints them):

- ``pfm_metaworld_k{1,2,D,10}``: PointFlowMatch at the Meta-World preset, the ``metaworld``
  budget's policy flags (benchmarking/pfm_benchmark/budgets.py: horizon 4, n_obs_steps 2,
  n_action_steps 3; it sets no width, so the widths are the config's defaults), 512 points,
  DP3's 9-D state and Meta-World's 4-D action; D is the preset's num_inference_steps (1), 10
  the presets' earlier one.
- ``pfm_cpu_k{1,2,D,10}``: PointFlowMatch at the Panda CPU preset (configs/cpu.json), 256 points,
  the 10-D end effector (xyz, rot6d, gripper) as state and action; D is the preset's k.
- ``diffusion_dp3``: LeRobot's ``diffusion`` in a DP3-like setting: the Meta-World budget's
  diffusion flags (U-Net widths 64, 128, the same chunking as above, 84 px crop of a 96 px
  image) and the harness's image-baseline flags (ResNet-18 with group norm), with DDIM and 10
  inference steps, as DP3 samples.
- ``diffusion_default``: LeRobot's ``diffusion`` at its defaults (horizon 64, 32 actions
  executed, DDPM with 100 steps, widths 512, 1024, 2048, ResNet-18 with batch norm) on a
  96 px image, the Panda's 10-D state and action.

Every policy is randomly initialized (the latency does not depend on the weights) and runs
offline: diffusion's ResNet gets no pretrained weights (its only override at the defaults).
Normalization statistics are made up (:func:`dataset_stats`), so that every normalizer step
does its work.

What one timed call is. The policy runs a control loop of ``select_action`` ticks, one raw
observation per tick (fresh tensors: state (S,), cloud (N, 3) or image (3, H, W), float32,
unbatched, as LeRobot's robot and env paths hand them to the pre-processor before batching).
The timed call is the tick whose action queue is empty, so the policy predicts a new chunk
(encodes the observation history and integrates the flow / reverses the diffusion over all k
steps); the ``n_action_steps - 1`` ticks after it pop queued actions and run untimed. So the
policy is never reset between calls and its history holds ``n_obs_steps`` real, distinct
frames, as on a robot (the first chunk after a reset sees its frame repeated; the warm-up,
at least one chunk and as many as the history needs, fills it with real frames). Each timed
call is checked to have run the U-Net k times, and each untimed tick not at all.

Breakdown (all in ms, batch 1):

- ``pre``: the pre-processor pipeline (``make_pre_post_processors``: checks, batching, device,
  point-cloud steps, normalization), timed around the call;
- ``encoder``: the observation encoder's forward (PointFlowMatch: the PointNet,
  ``PointFlowMatchModel.encoder``, one call on all n_obs_steps clouds; diffusion: its
  ResNet-18 image encoder(s)), and ``unet``: the U-Net's forwards, all k of them summed
  (``PointFlowMatchModel.velocity_net``; diffusion's ``unet``), ``unet/step`` = unet / k.
  Both are measured by forward pre-hooks and hooks on those modules in the same timed calls
  (a hook pair costs a few microseconds; on a GPU each hook synchronizes the device first);
- ``post``: the post-processor pipeline, timed around the call;
- ``overhead``: total - (pre + encoder + unet + post): what the LeRobot policy call adds
  around the networks (observation queues, shape checks, the condition's concatenation, the
  initial noise and the solver's or scheduler's arithmetic between the U-Net calls).

Every part lies inside its call's total, so per call the parts sum to at most the total
(``overhead`` >= 0). The table gives medians over the timed calls (``total`` also its 90th
percentile); ``--json`` records medians, 90th percentiles and means (means add up: mean
total = the sum of the parts' means + mean overhead). Calls run under ``torch.inference_mode``
at each ``--threads`` count (``torch.set_num_threads``). Nothing is written unless ``--json``
names a file.

``--max-row-s`` (default 120 s; 0: none) caps what one row may take: LeRobot's default
diffusion takes about 100 s per call on a 2-core CPU, so that row gets its minimum warm-up and
as many calls as fit (at least one); the table marks a row so cut short with ``*``.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import math
import os
import platform
import shlex
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.factory import make_pre_post_processors
from lerobot.utils.constants import ACTION, OBS_IMAGE, OBS_STATE
from torch import nn

import lerobot_pointflowmatch  # noqa: F401  (registers the policy type and its processor steps)
from lerobot_pointflowmatch import PointFlowMatchConfig, PointFlowMatchPolicy
from lerobot_pointflowmatch.envs.metaworld import defaults as metaworld
from lerobot_pointflowmatch.flows import objective_configs
from lerobot_pointflowmatch.geometry.layout import EE_SPEC, ActionLayout

REPO = Path(__file__).resolve().parents[1]
CLOUD_KEY = "observation.pointcloud"
MIN_CALLS = 50  # fewer timed calls make the 90th percentile meaningless (--quick excepted)
PANDA_DIM = 10  # the Panda's end effector: xyz, rot6d, gripper (state and action)
IMAGE_SIZE = 96  # diffusion's camera image side (px): the benchmark budgets' image_size
OLD_DEFAULT_K = 10  # the presets' k before the k sweeps set it to 1: a row beside the default


# ----------------------------------------------------------------------------- presets
def preset_policy(name: str) -> dict[str, Any]:
    """The policy section of ``configs/<name>.json`` as PointFlowMatchConfig keyword arguments
    (lists as tuples, the objective as its config object, no ``type``)."""
    section = json.loads((REPO / "configs" / f"{name}.json").read_text())["policy"]
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in section.items() if k != "type"}
    if isinstance(kwargs.get("objective"), dict):
        objective = dict(kwargs["objective"])
        kwargs["objective"] = objective_configs()[objective.pop("type", "cfm")](**objective)
    return kwargs


def budget_policy_flags(flags: Sequence[str]) -> dict[str, Any]:
    """``("--policy.horizon=4", "--policy.down_dims=[64,128]")`` -> ``{"horizon": 4,
    "down_dims": (64, 128)}`` (values read as JSON, lists as tuples, otherwise the string).
    Top-level fields only: a nested one (``--policy.objective.type``) is a ValueError."""
    out: dict[str, Any] = {}
    for flag in flags:
        key, value = flag.removeprefix("--policy.").split("=", 1)
        if "." in key:
            raise ValueError(f"{flag}: a nested field, which these presets do not set.")
        try:
            parsed = json.loads(value)
        except json.JSONDecodeError:
            parsed = value
        out[key] = tuple(parsed) if isinstance(parsed, list) else parsed
    return out


def metaworld_budget_flags() -> tuple[dict[str, Any], dict[str, Any]]:
    """(PointFlowMatch's, diffusion's) policy settings of the ``metaworld`` budget, read from the
    benchmark harness (``benchmarking/``, installed by ``make setup``; else imported from the
    clone). Diffusion's include the harness's image-baseline flags (a ResNet-18 from random
    weights, with group norm)."""
    try:
        from pfm_benchmark import budgets, commands
    except ImportError:
        sys.path.insert(0, str(REPO / "benchmarking"))
        from pfm_benchmark import budgets, commands
    budget = budgets.BUDGETS["metaworld"]
    diffusion = (*commands.IMAGE_BASELINE_FLAGS, *budget.diffusion_flags)
    return budget_policy_flags(budget.pfm_flags), budget_policy_flags(diffusion)


# ----------------------------------------------------------------------------- cases
@dataclass(frozen=True)
class CaseSpec:
    """One configuration (a row per thread count): the policy config, its features and input.

    ``make_config`` returns a config without features; :func:`with_features` adds state (S,),
    action (A,) and either the cloud (N, 3) (a STATE feature, as the plugin expects) or the
    image (3, H, W).
    """

    name: str
    description: str
    policy: str  # "pointflowmatch" or "diffusion"
    make_config: Callable[[], PreTrainedConfig]
    state_dim: int
    action_dim: int
    points: int | None = None  # PointFlowMatch's cloud size N
    image_size: int | None = None  # diffusion's image side (px)

    @property
    def input_label(self) -> str:
        return f"{self.points} points" if self.points else f"image {self.image_size}px"


def pointflowmatch_config(
    base: dict[str, Any], k: int | None, layout: str, device: str
) -> PointFlowMatchConfig:
    """A PointFlowMatchConfig of ``base`` settings at k = ``k`` (None: the settings' own)."""
    kwargs = dict(base) | {"device": device, "push_to_hub": False, "action_layout": layout}
    if k is not None:
        kwargs["num_inference_steps"] = k
    return PointFlowMatchConfig(**kwargs)


def diffusion_config(base: dict[str, Any], device: str) -> PreTrainedConfig:
    """LeRobot's DiffusionConfig of ``base`` settings, offline: no pretrained ResNet weights."""
    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig

    kwargs = dict(base) | {"device": device, "push_to_hub": False, "pretrained_backbone_weights": None}
    return DiffusionConfig(**kwargs)


def default_k(base: dict[str, Any]) -> int:
    """The k a preset runs at: its own num_inference_steps, else PointFlowMatchConfig's default."""
    return int(base.get("num_inference_steps", PointFlowMatchConfig.num_inference_steps))


def case_specs(device: str = "cpu") -> dict[str, CaseSpec]:
    """Every row this benchmark knows, by name, in table order."""
    mw_pfm, mw_diffusion = metaworld_budget_flags()
    cpu = preset_policy("cpu")
    mw_layout = ActionLayout.from_names(list(metaworld.ACTION_NAMES)).spec()  # as its datasets declare
    specs: list[CaseSpec] = []
    for preset, base, points, state, action, layout in (
        ("metaworld", mw_pfm, 512, metaworld.STATE_DIM, metaworld.ACTION_DIM, mw_layout),
        ("cpu", cpu, 256, PANDA_DIM, PANDA_DIM, EE_SPEC),
    ):
        for k in dict.fromkeys((1, 2, default_k(base), OLD_DEFAULT_K)):
            label = "Meta-World preset (metaworld budget)" if preset == "metaworld" else "Panda CPU preset"
            specs.append(
                CaseSpec(
                    f"pfm_{preset}_k{k}",
                    f"PointFlowMatch, {label}, k={k}",
                    "pointflowmatch",
                    partial(pointflowmatch_config, base, k, layout, device),
                    state,
                    action,
                    points=points,
                )
            )
    dp3 = mw_diffusion | {"noise_scheduler_type": "DDIM", "num_inference_steps": 10}
    specs.append(
        CaseSpec(
            "diffusion_dp3",
            "LeRobot diffusion, DP3-like (metaworld budget's flags, DDIM, 10 steps)",
            "diffusion",
            partial(diffusion_config, dp3, device),
            metaworld.STATE_DIM,
            metaworld.ACTION_DIM,
            image_size=IMAGE_SIZE,
        )
    )
    specs.append(
        CaseSpec(
            "diffusion_default",
            "LeRobot diffusion at its defaults (DDPM, 100 steps)",
            "diffusion",
            partial(diffusion_config, {}, device),
            PANDA_DIM,
            PANDA_DIM,
            image_size=IMAGE_SIZE,
        )
    )
    return {spec.name: spec for spec in specs}


def with_features(config: PreTrainedConfig, spec: CaseSpec) -> PreTrainedConfig:
    """Set ``config``'s input and output features for ``spec`` (in place) and return it."""
    inputs = {OBS_STATE: PolicyFeature(FeatureType.STATE, (spec.state_dim,))}
    if spec.points is not None:
        inputs[CLOUD_KEY] = PolicyFeature(FeatureType.STATE, (spec.points, 3))
    else:
        inputs[OBS_IMAGE] = PolicyFeature(FeatureType.VISUAL, (3, spec.image_size, spec.image_size))
    config.input_features = inputs
    config.output_features = {ACTION: PolicyFeature(FeatureType.ACTION, (spec.action_dim,))}
    return config


def dataset_stats(config: PreTrainedConfig) -> dict[str, dict[str, np.ndarray]]:
    """Made-up LeRobot dataset statistics (min, max, mean, std as float32 arrays) for every
    feature of ``config``: vectors span [-1, 1] per dimension (the cloud per channel, (3,)),
    images [0, 1] per channel ((3, 1, 1), as LeRobot stores them)."""
    stats = {}
    for key, feature in {**config.input_features, **config.output_features}.items():
        if feature.type is FeatureType.VISUAL:
            shape, low, high, mean, std = (feature.shape[0], 1, 1), 0.0, 1.0, 0.5, 0.25
        else:
            shape, low, high, mean, std = (feature.shape[-1],), -1.0, 1.0, 0.0, 0.5
        stats[key] = {
            name: np.full(shape, value, dtype=np.float32)
            for name, value in (("min", low), ("max", high), ("mean", mean), ("std", std))
        }
    return stats


@dataclass
class Case:
    """A built configuration: the policy in eval mode, its processors, the modules timed as the
    encoder and the U-Net, and a pool of raw observations (one per tick, cycled)."""

    spec: CaseSpec
    config: PreTrainedConfig
    policy: nn.Module
    pre: Callable[[dict[str, Any]], dict[str, Any]]
    post: Callable[[torch.Tensor], torch.Tensor]
    encoders: list[nn.Module]
    unet: nn.Module
    k: int
    observations: list[dict[str, torch.Tensor]] = field(repr=False)

    @property
    def params_m(self) -> float:
        """Parameters of the model in millions (PointFlowMatch: without an EMA copy)."""
        model = self.policy.model if isinstance(self.policy, PointFlowMatchPolicy) else self.policy
        return sum(p.numel() for p in model.parameters()) / 1e6


def raw_observations(spec: CaseSpec, count: int, seed: int = 0) -> list[dict[str, torch.Tensor]]:
    """``count`` distinct raw observations: state (S,) and cloud (N, 3) uniform in [-1, 1], or an
    image (3, H, W) in [0, 1]; float32, unbatched."""
    generator = torch.Generator().manual_seed(seed)
    out = []
    for _ in range(count):
        obs = {OBS_STATE: torch.rand(spec.state_dim, generator=generator) * 2 - 1}
        if spec.points is not None:
            obs[CLOUD_KEY] = torch.rand(spec.points, 3, generator=generator) * 2 - 1
        else:
            obs[OBS_IMAGE] = torch.rand(3, spec.image_size, spec.image_size, generator=generator)
        out.append(obs)
    return out


def build_case(spec: CaseSpec, seed: int = 0) -> Case:
    """Build ``spec``'s policy (random weights, eval mode) and its pre/post-processors through
    LeRobot's ``make_pre_post_processors`` with :func:`dataset_stats`."""
    torch.manual_seed(seed)
    config = with_features(spec.make_config(), spec)
    if spec.policy == "pointflowmatch":
        policy = PointFlowMatchPolicy(config)
        model = policy.inference_model
        encoders, unet, k = [model.encoder], model.velocity_net, config.num_inference_steps
    else:
        from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy

        policy = DiffusionPolicy(config)
        rgb = policy.diffusion.rgb_encoder  # one encoder, or a ModuleList of one per camera
        encoders = list(rgb) if isinstance(rgb, nn.ModuleList) else [rgb]
        unet = policy.diffusion.unet
        k = config.num_inference_steps or config.num_train_timesteps
    policy.to(config.device).eval()
    pre, post = make_pre_post_processors(config, dataset_stats=dataset_stats(config))
    return Case(spec, config, policy, pre, post, encoders, unet, k, raw_observations(spec, 8, seed))


# ----------------------------------------------------------------------------- timing
def no_sync() -> None:
    """The CPU's device synchronization: nothing to wait for."""


class PartTimer:
    """Wall time spent inside modules' forwards, by forward pre-hooks and hooks.

    Args:
        parts: part name -> the modules whose forwards count as that part.
        sync: called before reading the clock (``torch.cuda.synchronize`` on a GPU), so that a
            part's time includes its queued kernels and not the ones before it.
    """

    def __init__(self, parts: dict[str, list[nn.Module]], sync: Callable[[], None] = no_sync) -> None:
        self.sync = sync
        self.seconds = dict.fromkeys(parts, 0.0)
        self.calls = dict.fromkeys(parts, 0)
        self._started: dict[int, float] = {}
        self._handles = []
        for name, modules in parts.items():
            for module in modules:
                self._handles.append(module.register_forward_pre_hook(partial(self._start, name)))
                self._handles.append(module.register_forward_hook(partial(self._stop, name)))

    def _start(self, name: str, module: nn.Module, args: Any) -> None:
        self.sync()
        self._started[id(module)] = time.perf_counter()

    def _stop(self, name: str, module: nn.Module, args: Any, output: Any) -> None:
        self.sync()
        self.seconds[name] += time.perf_counter() - self._started.pop(id(module))
        self.calls[name] += 1

    def take(self) -> tuple[dict[str, float], dict[str, int]]:
        """(seconds, forward calls) per part since the last take; resets both."""
        out = dict(self.seconds), dict(self.calls)
        self.seconds = dict.fromkeys(self.seconds, 0.0)
        self.calls = dict.fromkeys(self.calls, 0)
        return out

    def remove(self) -> None:
        for handle in self._handles:
            handle.remove()


PARTS = ("pre", "encoder", "unet", "post", "overhead")


def summary(seconds: Sequence[float]) -> dict[str, float]:
    """Milliseconds: median, 90th percentile (linear interpolation) and mean of ``seconds``."""
    ms = np.asarray(seconds, dtype=np.float64) * 1e3
    return {"median": float(np.median(ms)), "p90": float(np.percentile(ms, 90)), "mean": float(ms.mean())}


def min_warmup(config: PreTrainedConfig) -> int:
    """The fewest warm-up chunks after which the history holds only real frames: each chunk's
    call and its n_action_steps - 1 popping ticks observe n_action_steps frames, and the next
    call needs n_obs_steps - 1 earlier ones; at least one (lazy initialization)."""
    return max(1, math.ceil((config.n_obs_steps - 1) / config.n_action_steps))


def measure(
    case: Case,
    threads: int,
    warmup: int,
    calls: int,
    sync: Callable[[], None] = no_sync,
    max_seconds: float | None = None,
) -> dict[str, Any]:
    """Time ``calls`` chunk-predicting policy calls of ``case`` at ``threads`` torch threads,
    after ``warmup`` untimed ones (at least :func:`min_warmup`, so the history is real frames).

    ``max_seconds`` (None: no limit) caps a row whose single call takes seconds (LeRobot's
    default diffusion on a CPU): the warm-up stops once it ran ``max_seconds / 4`` and the
    timed calls once they ran ``max_seconds`` (at least :func:`min_warmup` warm-ups and one
    timed call); ``time_capped`` says whether that cut the row short.

    Returns:
        ``{"threads", "calls" (timed, made), "warmup" (made), "k", "time_capped", "ms": {part:
        {"median", "p90", "mean"}}}`` for ``total``, each of :data:`PARTS` and
        ``unet_per_step``, in milliseconds.
    Raises:
        RuntimeError: a timed call that did not run the U-Net k times (it predicted no new
            chunk), or an untimed tick that ran it.
    """
    torch.set_num_threads(threads)
    config, policy = case.config, case.policy
    warmup = max(warmup, min_warmup(config))
    timer = PartTimer({"encoder": case.encoders, "unet": [case.unet]}, sync)
    samples: dict[str, list[float]] = {name: [] for name in ("total", *PARTS)}
    tick = 0

    def observation() -> dict[str, torch.Tensor]:
        nonlocal tick
        tick += 1
        return dict(case.observations[tick % len(case.observations)])

    def chunk_call() -> dict[str, float]:
        """One tick that predicts a chunk, then the ticks that pop its queued actions (untimed,
        as the robot's next ticks); the timed call's total and parts in seconds."""
        timer.take()
        raw = observation()
        start = time.perf_counter()
        batch = case.pre(raw)
        sync()
        after_pre = time.perf_counter()
        action = policy.select_action(batch)
        sync()
        after_policy = time.perf_counter()
        case.post(action)  # the post-processor ends on the CPU: that waits for the device
        end = time.perf_counter()
        parts, forwards = timer.take()
        if forwards["unet"] != case.k or forwards["encoder"] < 1:
            raise RuntimeError(
                f"{case.spec.name}: a call ran the U-Net {forwards['unet']} times and the encoder "
                f"{forwards['encoder']} times; a new chunk runs them {case.k} times and at least once."
            )
        for _ in range(config.n_action_steps - 1):
            case.post(policy.select_action(case.pre(observation())))
        if timer.take()[1]["unet"]:
            raise RuntimeError(f"{case.spec.name}: a tick popping a queued action ran the U-Net.")
        timed = {"total": end - start, "pre": after_pre - start, "encoder": parts["encoder"]}
        timed |= {"unet": parts["unet"], "post": end - after_policy}
        timed["overhead"] = timed["total"] - sum(timed[p] for p in PARTS if p != "overhead")
        return timed

    capped, warmed = False, 0
    try:
        policy.reset()
        with torch.inference_mode():
            began = time.perf_counter()
            while warmed < warmup:
                spent = time.perf_counter() - began
                if warmed >= min_warmup(config) and max_seconds and spent > max_seconds / 4:
                    capped = True
                    break
                chunk_call()
                warmed += 1
            began = time.perf_counter()
            while len(samples["total"]) < calls:
                if samples["total"] and max_seconds and time.perf_counter() - began > max_seconds:
                    capped = True
                    break
                for name, value in chunk_call().items():
                    samples[name].append(value)
    finally:
        timer.remove()
    ms = {name: summary(values) for name, values in samples.items()}
    ms["unet_per_step"] = {stat: value / case.k for stat, value in ms["unet"].items()}
    made = len(samples["total"])
    return {"threads": threads, "calls": made, "warmup": warmed, "k": case.k, "time_capped": capped, "ms": ms}


# ----------------------------------------------------------------------------- report
def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (else what ``platform`` says)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def environment(device: str) -> dict[str, Any]:
    """What a result was measured with: the command line, versions, CPU, device."""
    gpu = torch.cuda.get_device_name(0) if device.startswith("cuda") and torch.cuda.is_available() else None
    return {
        "command": shlex.join([Path(sys.executable).name, *sys.argv]),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "lerobot": importlib.metadata.version("lerobot"),
        "cpu": cpu_model(),
        "cpu_count": os.cpu_count(),
        "device": device,
        "gpu": gpu,
        "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }


def row_record(case: Case, result: dict[str, Any]) -> dict[str, Any]:
    """One JSON row: the configuration and its :func:`measure` result."""
    config = case.config
    return {
        "config": case.spec.name,
        "description": case.spec.description,
        "policy": case.spec.policy,
        "input": case.spec.input_label,
        "horizon": config.horizon,
        "n_obs_steps": config.n_obs_steps,
        "n_action_steps": config.n_action_steps,
        "params_m": round(case.params_m, 3),
        **result,
    }


TABLE_HEADER = (
    "| config | policy | input | k | threads | calls | params (M) | total median ms | total p90 ms | pre ms "
    "| encoder ms | U-Net ms (all k) | U-Net ms/step | post ms | overhead ms |"
)


def table_row(row: dict[str, Any]) -> str:
    """A markdown row of a :func:`row_record` (medians, but the total's p90)."""
    ms = row["ms"]

    def cell(part: str, stat: str = "median") -> str:
        value = ms[part][stat]
        return f"{value:.2f}" if value < 10 else f"{value:.1f}"

    parts = " | ".join(cell(p) for p in ("pre", "encoder", "unet", "unet_per_step", "post", "overhead"))
    calls = f"{row['calls']}{'*' if row['time_capped'] else ''}"
    return (
        f"| {row['config']} | {row['policy']} | {row['input']} | {row['k']} | {row['threads']} | {calls} "
        f"| {row['params_m']:.2f} | {cell('total')} | {cell('total', 'p90')} | {parts} |"
    )


def print_table(rows: list[dict[str, Any]]) -> None:
    print(TABLE_HEADER)
    print("|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for row in rows:
        print(table_row(row))
    if any(row["time_capped"] for row in rows):
        print(
            "\n\\* the row reached --max-row-s, which cut its warm-up (to the fewest calls the history "
            "needs) or its timed calls short; the JSON has both counts."
        )


def run_cases(
    names: Sequence[str],
    threads: Sequence[int],
    warmup: int,
    calls: int,
    device: str = "cpu",
    specs: dict[str, CaseSpec] | None = None,
    max_seconds: float | None = None,
) -> list[dict[str, Any]]:
    """Build each configuration once and measure it at each thread count (:func:`measure`); one
    :func:`row_record` per (configuration, threads), in that order."""
    specs = specs if specs is not None else case_specs(device)
    sync = torch.cuda.synchronize if device.startswith("cuda") else no_sync
    rows = []
    for name in names:
        case = build_case(specs[name])
        for count in threads:
            rows.append(row_record(case, measure(case, count, warmup, calls, sync, max_seconds)))
            # Progress on stderr (a full run takes minutes); the table goes to stdout at the end.
            total = rows[-1]["ms"]["total"]["median"]
            print(f"  {name} at {count} threads: {total:.1f} ms", file=sys.stderr, flush=True)
    return rows


def check_rows(rows: list[dict[str, Any]]) -> None:
    """Refuse results that cannot be right: a non-finite or non-positive time, a part above the
    total, means that do not add up."""
    for row in rows:
        ms = row["ms"]
        for part, stats in ms.items():
            for stat, value in stats.items():
                positive = value > 0 or part == "overhead"  # overhead may round to 0
                if not (math.isfinite(value) and value >= 0 and positive):
                    raise RuntimeError(f"{row['config']}: {part} {stat} is {value} ms.")
        for part in PARTS:
            if ms[part]["median"] > ms["total"]["median"] * (1 + 1e-9):
                raise RuntimeError(f"{row['config']}: the median {part} exceeds the median total.")
        parts_mean = sum(ms[part]["mean"] for part in PARTS)
        if not math.isclose(parts_mean, ms["total"]["mean"], rel_tol=1e-6):
            raise RuntimeError(f"{row['config']}: the parts' means do not add up to the total's.")


def main(argv: Sequence[str] | None = None) -> None:
    specs = case_specs()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", nargs="+", default=list(specs), choices=list(specs), metavar="NAME")
    parser.add_argument("--threads", nargs="+", type=int, default=[1, 2], help="torch threads per row")
    parser.add_argument("--calls", type=int, default=100, help=f"timed calls per row (>= {MIN_CALLS})")
    parser.add_argument("--warmup", type=int, default=10, help="untimed calls first (at least n_obs_steps)")
    parser.add_argument(
        "--max-row-s", type=float, default=120.0, help="seconds one row may take (0: no limit), see above"
    )
    parser.add_argument("--quick", action="store_true", help="3 calls after 2 warm-ups: a smoke test")
    parser.add_argument("--json", type=Path, default=None, help="write the results here")
    parser.add_argument("--list", action="store_true", help="print the configurations and exit")
    args = parser.parse_args(argv)
    if args.list:
        for name, spec in specs.items():
            print(f"{name:20s} {spec.description}; {spec.input_label}")
        return
    if args.quick:
        args.warmup, args.calls = 2, 3
    elif args.calls < MIN_CALLS:
        parser.error(f"--calls {args.calls}: at least {MIN_CALLS} timed calls (or --quick for a smoke test).")
    if any(t < 1 for t in args.threads):
        parser.error("--threads: positive counts.")

    env = environment("cpu")
    print(
        f"torch {env['torch']}, lerobot {env['lerobot']}, CPU {env['cpu']} ({env['cpu_count']} cores); "
        f"batch 1, {args.calls} timed calls after {args.warmup} warm-ups per row; medians in ms "
        "(total: also p90)\n",
        flush=True,
    )
    rows = run_cases(
        args.configs, args.threads, args.warmup, args.calls, specs=specs, max_seconds=args.max_row_s or None
    )
    print_table(rows)
    check_rows(rows)
    if args.json is not None:
        record = {"benchmark": "bench_latency", **env, "threads": args.threads, "warmup": args.warmup}
        record["max_row_s"] = args.max_row_s
        record["rows"] = rows
        args.json.write_text(json.dumps(record, indent=2) + "\n")
        print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()
