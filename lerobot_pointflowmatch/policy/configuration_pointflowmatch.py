"""Configuration of the PointFlowMatch policy (registered as ``--policy.type=pointflowmatch``)."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode
from lerobot.optim.optimizers import AdamWConfig
from lerobot.optim.schedulers import DiffuserSchedulerConfig
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_pointflowmatch.data.column_queries import enable_for_pointflowmatch
from lerobot_pointflowmatch.errors import ConfigError
from lerobot_pointflowmatch.flows import CFMConfig, ObjectiveConfig, objective_configs
from lerobot_pointflowmatch.geometry.layout import ActionLayout, LayoutError, action_names
from lerobot_pointflowmatch.models.pointnet import NORMS
from lerobot_pointflowmatch.processor.config import PointCloudProcessingConfig
from lerobot_pointflowmatch.processor.steps import OBS_POINTCLOUD


@PreTrainedConfig.register_subclass("pointflowmatch")
@dataclass
class PointFlowMatchConfig(PreTrainedConfig):
    """PointFlowMatch (Chisari et al., CoRL 2024): a PointNet encodes the last ``n_obs_steps``
    point clouds, and a conditional 1D U-Net trained by conditional flow matching generates
    ``horizon`` future actions of any robot, described by an action layout (``action_layout``).

    The defaults are the CPU preset (``configs/cpu.json``), sized to train on a CPU;
    ``configs/paper.json`` holds the paper's sizes. An invalid setting raises
    :class:`~lerobot_pointflowmatch.errors.ConfigError` when the config is built, one line
    naming each field at fault and its fix (on the command line, lerobot-train's last line).

    Inputs: ``observation.state`` (S,) (any robot state: joints, an end-effector pose) and
    ``pointcloud_key`` (N, 3), or (N, 6) with colour when ``use_color``. Output: ``action`` (A,).

    Observation and action structure:
        action_layout: what each action dimension is: comma-separated blocks ``NAME:WIDTH``
            (Euclidean: joints, positions, deltas), ``[NAME:]rot6d`` (a rotation, 6 wide,
            orthonormalized after sampling, on SO(3) for cfm_so3) and ``[NAME:]gripper`` (1
            wide, clipped to its range), each with an optional ``*WEIGHT`` in the loss
            (default 1 per dimension, 0.1 for a gripper). Empty (default): the dataset declares
            it through its action names (``pfm-record``'s: "xyz:3, rot6d, gripper"), else every
            dimension is Euclidean ("action:A"). Resolved when the policy is built and saved
            with it. See :mod:`lerobot_pointflowmatch.geometry.layout`.
        n_obs_steps: frames of (state, cloud) history given to the policy, >= 1 (paper: 2).
        horizon: future actions predicted per inference (paper: 32). A positive multiple of
            ``2 ** (len(down_dims) - 1)`` because the U-Net halves the sequence per level.
        n_action_steps: actions executed before predicting again, in [1, horizon] (paper: 1,
            receding horizon; CPU preset: 8, half the chunk; docs/measurements.md#the-main-job
            compares the two).
        frame_stride: dataset frames (>= 1) between consecutive observations and actions. The
            paper subsamples 20 Hz demos by 3 (``frame_stride=3``); run the environment at
            ``dataset_fps / frame_stride`` so that one control step spans one stride.
        pointcloud_key: the observation key the policy reads the cloud from.
        use_color: expect (N, 6) clouds, xyz then rgb.

    Point-cloud processing (``cloud``, a :class:`PointCloudProcessingConfig`; all off by
    default): the pre-processor steps that turn depth images or raw clouds into the policy's
    fixed-size cloud: depth to points (``cloud.cameras``), workspace crop
    (``cloud.crop_low/high``), voxel downsampling (``cloud.voxel_size``), statistical outlier
    removal (``cloud.outlier_neighbors``), sampling to ``cloud.num_points`` (random in
    training, ``cloud.eval_sampling`` at inference). Saved with the policy, so evaluation
    repeats exactly what training did.

    Normalization (see docs/policy.md#decisions):
        normalization_mapping: LeRobot's per-feature-type modes. The point cloud is a STATE
            feature for LeRobot, so it is min-max normalized with its own dataset statistics
            (the workspace extent), like ``observation.state``.
        min_normalization_range: statistics whose range (max - min, or std) is below this are
            widened to it, so a dimension that never moves in the demos (a fixed orientation,
            an always-open gripper) cannot turn float noise into huge normalized values.

    Point-cloud encoder (PointNet without T-nets):
        pointnet_point_dims: widths of the shared per-point MLP (paper: 64, 128, 1024).
        pointnet_head_dims: widths of the head after max-pooling (paper: 512, 256).
        pointnet_norm: "batch" (paper), "layer" (default: the same in train and eval mode, no
            cross-process statistics under DDP) or "none".

    Velocity network (conditional 1D U-Net with FiLM):
        down_dims, kernel_size, n_groups: U-Net widths (each divisible by ``n_groups``),
            temporal kernel, GroupNorm groups.
        time_embed_dim: sinusoidal time embedding size, even (paper: 256).

    Objective and inference:
        objective: the training objective and its settings (an :class:`ObjectiveConfig`;
            ``--policy.objective.type=...`` picks it, ``--policy.objective.<field>=...`` sets its
            fields; README's objectives table lists them): "cfm" (Euclidean conditional flow
            matching, the paper's default; the CPU preset predicts the clean chunk, see
            ``flows/cfm.py``), "cfm_so3" (xyz and gripper as "cfm", the orientation flowing
            along SO(3) geodesics from an IGSO(3) start; predicting velocities, the network
            outputs an angular velocity (3 values) per rot6d block) or "ddim" (the paper's
            diffusion baseline, see ``flows/ddim.py``).
        num_inference_steps: k >= 1 Euler steps (DDIM steps for "ddim", at most its
            ``train_steps``) at inference; change it at eval time freely. The default, 1, is
            for predicting the clean chunk (the default objective), whose success at k = 1 is
            within the seeds' noise of the best k on the Panda tasks and Meta-World (configs/
            README.md); velocity and noise predictions need several steps (k = 10).
        mask_loss_for_padding: ignore action steps past the episode end. Off by default:
            LeRobot pads by repeating the last frame, which teaches the policy to stop.
        gripper_range: (low, high), low < high: after unnormalization every gripper block is
            clipped to this range; None (default): to the range the demos span (the action
            statistics' min and max).

    EMA and optimization:
        use_ema: keep an exponential moving average of the weights; it acts at inference.
            On LeRobot 0.4.4 and 0.6 the policy keeps it, saved beside the trained weights (so
            resuming training is exact). On 0.7 lerobot-train's EMA is the EMA: pass
            ``compat.ema_train_flags(use_ema, ema_half_life_steps)`` (``pfm-quickstart`` does),
            and evaluate the checkpoint's ``pretrained_model_ema/``.
        ema_half_life_steps: optimizer steps (> 0) after which an old weight's share halves
            (paper: 1000 batches). Early on the decay is capped at (1 + n) / (10 + n).
        optimizer_*: AdamW preset; scheduler_*: cosine schedule with linear warm-up.
    """

    n_obs_steps: int = 2
    horizon: int = 16
    n_action_steps: int = 8
    frame_stride: int = 1

    pointcloud_key: str = OBS_POINTCLOUD
    use_color: bool = False
    cloud: PointCloudProcessingConfig = field(default_factory=PointCloudProcessingConfig)

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "STATE": NormalizationMode.MIN_MAX,
            "ACTION": NormalizationMode.MIN_MAX,
        }
    )
    min_normalization_range: float = 1e-2

    pointnet_point_dims: tuple[int, ...] = (64, 128, 128)
    pointnet_head_dims: tuple[int, ...] = (128, 64)
    pointnet_norm: str = "layer"

    down_dims: tuple[int, ...] = (32, 64, 128)
    kernel_size: int = 5
    n_groups: int = 8
    time_embed_dim: int = 64

    action_layout: str = ""

    objective: ObjectiveConfig = field(default_factory=CFMConfig)  # or, in Python, a registered name
    num_inference_steps: int = 1
    mask_loss_for_padding: bool = False
    gripper_range: tuple[float, float] | None = None

    use_ema: bool = True
    ema_half_life_steps: float = 200.0

    optimizer_lr: float = 1e-3
    optimizer_betas: tuple[float, float] = (0.95, 0.999)
    optimizer_eps: float = 1e-8
    optimizer_weight_decay: float = 1e-6
    optimizer_grad_clip_norm: float = 10.0
    scheduler_name: str = "cosine"
    scheduler_warmup_steps: int = 100

    def __post_init__(self) -> None:
        super().__post_init__()
        problems = []
        factor = 2 ** (len(self.down_dims) - 1)
        if self.horizon < 1 or self.horizon % factor:
            problems.append(
                f"horizon={self.horizon} is not compatible with down_dims={tuple(self.down_dims)}: "
                f"the U-Net halves the sequence {len(self.down_dims) - 1} times, so horizon must be a "
                f"positive multiple of {factor} (e.g. {factor * max(1, round(self.horizon / factor))})."
            )
        if not 1 <= self.n_action_steps <= self.horizon:
            problems.append(f"n_action_steps={self.n_action_steps} must be in [1, horizon={self.horizon}].")
        if self.n_obs_steps < 1:
            problems.append(f"n_obs_steps={self.n_obs_steps} must be >= 1.")
        if self.frame_stride < 1:
            problems.append(f"frame_stride={self.frame_stride} must be >= 1.")
        if isinstance(self.objective, str):  # in Python, a name stands for that objective's defaults
            known = objective_configs()
            if self.objective in known:
                self.objective = known[self.objective]()
        if not isinstance(self.objective, ObjectiveConfig):
            problems.append(
                f"objective={self.objective!r} is unknown; choose one of {sorted(objective_configs())} "
                "(--policy.objective.type=...)."
            )
        else:
            problems.extend(self.objective.problems())
            if self.action_layout:
                try:
                    problems.extend(self.objective.layout_problems(ActionLayout.parse(self.action_layout)))
                except LayoutError as error:
                    problems.append(f"action_layout={self.action_layout!r}: {error}")
            most = self.objective.max_inference_steps
            if most is not None and self.num_inference_steps > most:
                problems.append(
                    f"num_inference_steps={self.num_inference_steps} exceeds {most}, the most the "
                    f"'{self.objective.type}' objective takes (one step per training timestep)."
                )
        if self.num_inference_steps < 1:
            problems.append(f"num_inference_steps={self.num_inference_steps} must be >= 1.")
        prediction = getattr(self.objective, "prediction_type", "sample")
        if self.num_inference_steps == 1 and prediction != "sample":
            logging.warning(
                "num_inference_steps=1 with prediction_type=%r: one step suits predicting the clean "
                "chunk; velocity and noise predictions need several (pass --policy.num_inference_steps=10).",
                prediction,
            )
        if self.pointnet_norm not in NORMS:
            problems.append(f"pointnet_norm={self.pointnet_norm!r} is unknown; choose one of {NORMS}.")
        bad_widths = [w for w in self.down_dims if w % self.n_groups]
        if bad_widths:
            problems.append(f"down_dims {bad_widths} are not divisible by n_groups={self.n_groups}.")
        if self.time_embed_dim % 2:
            problems.append(f"time_embed_dim={self.time_embed_dim} must be even.")
        if self.gripper_range is not None and not self.gripper_range[0] < self.gripper_range[1]:
            problems.append(f"gripper_range={tuple(self.gripper_range)} must be (low, high) with low < high.")
        if self.ema_half_life_steps <= 0:
            problems.append(f"ema_half_life_steps={self.ema_half_life_steps} must be > 0.")
        problems.extend(self.cloud.problems())
        if problems:
            raise ConfigError.listing("PointFlowMatchConfig", problems)
        # Training this policy reads its dataset with tensor columns (same samples, a fraction of
        # the loader's CPU): made before lerobot-train loads the dataset; PFM_FAST_DATASET=0 opts out.
        enable_for_pointflowmatch()

    @property
    def layout(self) -> ActionLayout:
        """The action layout (:attr:`action_layout`, resolved by :meth:`validate_features`)."""
        if not self.action_layout:
            raise ValueError(
                "action_layout is not resolved yet: call validate_features() with the action feature set."
            )
        return ActionLayout.parse(self.action_layout)

    def declare_layout_from_features(self, features: dict[str, dict]) -> None:
        """Take the action layout a dataset declares through its action names (LeRobot's
        ``meta.features``), unless ``action_layout`` is already set."""
        if self.action_layout or ACTION not in features:
            return
        names = action_names(features[ACTION])
        if names is None:
            return
        layout = ActionLayout.from_names(names)
        if layout.of_kind("rot6d") or layout.of_kind("gripper"):
            logging.info(
                "PointFlowMatch reads the action layout '%s' from the dataset's action names.", layout
            )
            self.action_layout = layout.spec()

    @property
    def point_dim(self) -> int:
        """Channels per point: 3 (xyz) or 6 (xyz + rgb)."""
        return 6 if self.use_color else 3

    @property
    def observation_delta_indices(self) -> list[int]:
        return [-(self.n_obs_steps - 1 - i) * self.frame_stride for i in range(self.n_obs_steps)]

    @property
    def action_delta_indices(self) -> list[int]:
        return [i * self.frame_stride for i in range(self.horizon)]

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(
            lr=self.optimizer_lr,
            betas=self.optimizer_betas,
            eps=self.optimizer_eps,
            weight_decay=self.optimizer_weight_decay,
            grad_clip_norm=self.optimizer_grad_clip_norm,
        )

    def get_scheduler_preset(self) -> DiffuserSchedulerConfig:
        return DiffuserSchedulerConfig(name=self.scheduler_name, num_warmup_steps=self.scheduler_warmup_steps)

    def validate_features(self) -> None:
        """Check the features the policy needs; change nothing.

        Needed: ``observation.state`` (S,); the cloud at ``pointcloud_key`` (N, 3 or 6), unless
        ``cloud.cameras`` build it from depth images ((H, W) or LeRobot's (1, H, W) per camera);
        ``action`` (A,) matching the action layout (empty: all Euclidean). What the policy derives
        from them (the layout's default, the inputs it reads, the model's inputs) is in
        :mod:`lerobot_pointflowmatch.policy.features`.
        """
        inputs = self.input_features or {}
        available = sorted(inputs)
        state = inputs.get(OBS_STATE)
        if state is None or len(state.shape) != 1:
            raise ValueError(
                f"PointFlowMatch needs '{OBS_STATE}' of shape (S,) among the inputs; got {available} "
                f"(shape {None if state is None else tuple(state.shape)})."
            )
        for camera in self.cloud.cameras:
            depth = inputs.get(camera.depth_key)
            if depth is None:
                continue  # not declared: the observation must carry it (checked per call)
            shape = tuple(depth.shape)
            image = shape[1:] if len(shape) == 3 and shape[0] == 1 else shape
            if len(image) != 2 or 0 in image:
                raise ValueError(
                    f"camera '{camera.depth_key}': its depth feature has shape {shape}; expected a depth "
                    "image (H, W), or (1, H, W) as LeRobot 0.6+ store depth, with H, W > 0."
                )
        cloud = inputs.get(self.pointcloud_key)
        if cloud is None and not self.cloud.cameras:
            raise ValueError(
                f"PointFlowMatch needs a point cloud '{self.pointcloud_key}' of shape (N, {self.point_dim}) "
                f"among the inputs; got {available}. Set --policy.pointcloud_key if it lives elsewhere."
            )
        if cloud is not None:
            if len(cloud.shape) != 2 or cloud.shape[1] != self.point_dim:
                raise ValueError(
                    f"'{self.pointcloud_key}' has shape {tuple(cloud.shape)}, expected (N, {self.point_dim}) "
                    f"({'xyz + rgb, use_color=True' if self.use_color else 'xyz, use_color=False'})."
                )
            if cloud.type not in (FeatureType.STATE, FeatureType.ENV):
                raise ValueError(f"'{self.pointcloud_key}' must be a numeric feature, got type {cloud.type}.")
        action = (self.output_features or {}).get(ACTION)
        if action is None or len(action.shape) != 1:
            raise ValueError(
                f"PointFlowMatch predicts an '{ACTION}' of shape (A,) among the outputs; got "
                f"{None if action is None else tuple(action.shape)}."
            )
        action_dim = action.shape[0]
        layout = ActionLayout.parse(self.action_layout) if self.action_layout else None
        if layout is not None and layout.dim != action_dim:
            widths = " + ".join(str(b.width) for b in layout.blocks)
            raise ValueError(
                f"action_layout '{layout}' covers {layout.dim} dims ({widths}) but '{ACTION}' has "
                f"{action_dim}; declare one block per action dimension."
            )
        problems = self.objective.layout_problems(layout or ActionLayout.euclidean(action_dim))
        if problems:
            raise ValueError("Invalid PointFlowMatchConfig:\n  - " + "\n  - ".join(problems))
