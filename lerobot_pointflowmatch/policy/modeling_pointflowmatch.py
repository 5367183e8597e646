"""PointFlowMatch policy: a thin LeRobot ``PreTrainedPolicy`` over :class:`PointFlowMatchModel`.

The policy owns the public API (observation queues, receding-horizon execution, EMA,
loading); the model owns the maths (encode the history, train and sample the flow).

Inputs are checked once, by the pre-processor (shapes, NaN, empty clouds); the policy checks
only shapes and keys, which cost no device sync.
"""

from __future__ import annotations

import copy
import logging
from collections import deque

import safetensors.torch
import torch
from huggingface_hub import ModelCard, ModelCardData
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.policies.utils import populate_queues
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor, nn

from lerobot_pointflowmatch import compat
from lerobot_pointflowmatch.flows import FlowObjective
from lerobot_pointflowmatch.models.pointnet import PointNetEncoder
from lerobot_pointflowmatch.models.unet1d import ConditionalUnet1d
from lerobot_pointflowmatch.policy.configuration_pointflowmatch import PointFlowMatchConfig
from lerobot_pointflowmatch.policy.features import action_layout, resolve_features
from lerobot_pointflowmatch.processor.checks import check_pointcloud


def make_objective(config: PointFlowMatchConfig) -> FlowObjective:
    """The training objective ``config.objective`` describes, for the config's action layout."""
    return config.objective.build(action_layout(config))


class PointFlowMatchModel(nn.Module):
    """PointNet over each frame's cloud, concatenated with the state, conditions a 1D U-Net
    velocity field over the action horizon.

    All tensors are in normalized space.
    """

    def __init__(self, config: PointFlowMatchConfig) -> None:
        super().__init__()
        self.config = config
        self.encoder = PointNetEncoder(
            in_dim=config.point_dim,
            point_dims=config.pointnet_point_dims,
            head_dims=config.pointnet_head_dims,
            norm=config.pointnet_norm,
        )
        state_dim = config.robot_state_feature.shape[0]
        self.cond_dim = config.n_obs_steps * (self.encoder.out_dim + state_dim)
        self.objective = make_objective(config)
        output = self.objective.output_layout
        self.velocity_net = ConditionalUnet1d(
            action_dim=self.objective.action_layout.dim,
            out_dim=output.dim,  # cfm_so3 / velocity: an angular velocity (3) per rot6d (6)
            cond_dim=self.cond_dim,
            down_dims=config.down_dims,
            kernel_size=config.kernel_size,
            n_groups=config.n_groups,
            time_embed_dim=config.time_embed_dim,
        )
        self.register_buffer("loss_weights", output.weights(), persistent=False)

    def condition(self, state: Tensor, cloud: Tensor) -> Tensor:
        """Encode the observation history into the global condition.

        Args:
            state: (B, T, S).
            cloud: (B, T, N, C).
        Returns:
            (B, T * (E + S)).
        """
        features = torch.cat([self.encoder(cloud), state], dim=-1)  # (B, T, E + S)
        return features.flatten(1)

    def compute_loss(self, state: Tensor, cloud: Tensor, actions: Tensor, pad: Tensor | None = None):
        """Weighted objective loss.

        Args:
            state: (B, T, S); cloud: (B, T, N, C); actions: (B, H, A).
            pad: optional (B, H) bool, True where the action is padding (masked out).
        Returns:
            The scalar loss (the weighted mean over the output's dimensions) and a dict of
            per-block losses for logging, ``loss_<block name>`` for each block of the
            objective's ``output_layout`` (``loss_xyz``, ``loss_rot6d``, ``loss_gripper`` for
            the end effector; ``loss_rotvec`` for its rotation under cfm_so3 predicting velocities).
        """
        per_element = self.objective.loss(self.velocity_net, actions, self.condition(state, cloud))
        if pad is not None:
            per_element = per_element * (~pad)[..., None]
        components = per_element.mean(dim=(0, 1))  # (output_layout.dim,)
        loss = (components * self.loss_weights).sum() / self.loss_weights.sum()
        info = {
            f"loss_{b.name}": components[b.dims].mean().item() for b in self.objective.output_layout.blocks
        }
        return loss, info

    @torch.no_grad()
    def generate(
        self, state: Tensor, cloud: Tensor, num_steps: int, generator: torch.Generator | None = None
    ) -> Tensor:
        """Sample action sequences.

        Args:
            state: (B, T, S); cloud: (B, T, N, C).
            num_steps: k network evaluations.
        Returns:
            (B, horizon, A) normalized actions.
        """
        cond = self.condition(state, cloud)
        shape = (self.config.horizon, self.objective.action_layout.dim)
        return self.objective.sample(self.velocity_net, cond, shape, num_steps, generator)


class PointFlowMatchPolicy(PreTrainedPolicy):
    """PointFlowMatch as a LeRobot policy.

    ``forward`` trains on batches of (B, T, ...) observation histories and (B, H, A)
    action chunks; ``select_action`` takes one frame per call (a control tick), keeps the last
    ``n_obs_steps`` frames, predicts ``horizon`` actions and executes the first
    ``n_action_steps`` of them before predicting again. ``predict_action_chunk`` predicts a
    chunk and changes nothing: the history advances in ``select_action`` only.
    """

    config_class = PointFlowMatchConfig
    name = "pointflowmatch"

    def __init__(self, config: PointFlowMatchConfig, dataset_stats=None, dataset_meta=None, **kwargs) -> None:
        # dataset_stats is accepted for LeRobot's factory; normalization lives in the processors.
        # dataset_meta (LeRobot's make_policy passes it) declares the action layout through the
        # action's names when the config does not.
        super().__init__(config)
        if dataset_meta is not None:
            config.declare_layout_from_features(dataset_meta.features)
        config.validate_features()
        resolve_features(config)  # the layout's default and the inputs read, saved in config.json
        self.config = config
        self.model = PointFlowMatchModel(config)
        self.ema_model: PointFlowMatchModel | None = None
        if config.use_ema and compat.POLICY_EMA:
            self.ema_model = copy.deepcopy(self.model).requires_grad_(False)
        elif config.use_ema and dataset_meta is not None:  # training on LeRobot 0.7
            logging.info(
                "LeRobot %s: lerobot-train's --ema is the EMA and the policy keeps none; for "
                "ema_half_life_steps=%g pass %s.",
                compat.LEROBOT_VERSION,
                config.ema_half_life_steps,
                " ".join(compat.ema_train_flags(True, config.ema_half_life_steps)),
            )
        # Persisted so that a resumed run continues the EMA warm-up where it stopped.
        self.register_buffer("ema_num_updates", torch.zeros((), dtype=torch.long))
        self.reset()

    # ----------------------------------------------------------------- training
    def get_optim_params(self):
        return self.model.parameters()

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        state, cloud = self._history(batch)
        if ACTION not in batch:
            raise KeyError(f"Training batch has no '{ACTION}'; its keys are {sorted(batch)}.")
        actions = batch[ACTION]
        expected = (state.shape[0], self.config.horizon, self.model.objective.action_layout.dim)
        if tuple(actions.shape) != expected:
            raise ValueError(
                f"'{ACTION}' has shape {tuple(actions.shape)}, expected (B, horizon, A) = {expected}. "
                "LeRobot builds the chunk from config.action_delta_indices: was the dataset made with "
                "this config's delta_timestamps?"
            )
        pad = batch.get(f"{ACTION}_is_pad") if self.config.mask_loss_for_padding else None
        loss, info = self.model.compute_loss(state, cloud, actions, pad)
        return loss, info

    @torch.no_grad()
    def update(self) -> None:
        """EMA step (LeRobot 0.4.4 and 0.6; on 0.7 lerobot-train's own EMA averages the weights);
        LeRobot's training loop calls it after every optimizer step."""
        if self.ema_model is None:
            return
        n = int(self.ema_num_updates)
        base = 0.5 ** (1.0 / self.config.ema_half_life_steps)
        decay = min(base, (1 + n) / (10 + n))
        for ema_param, param in zip(self.ema_model.parameters(), self.model.parameters(), strict=True):
            ema_param.lerp_(param.detach(), 1.0 - decay)
        for ema_buf, buf in zip(self.ema_model.buffers(), self.model.buffers(), strict=True):
            ema_buf.copy_(buf)
        self.ema_num_updates += 1

    # ---------------------------------------------------------------- inference
    def reset(self) -> None:
        """Clear the observation and action queues; call at the start of every episode."""
        self._queues = {
            OBS_STATE: deque(maxlen=self.config.n_obs_steps),
            self.config.pointcloud_key: deque(maxlen=self.config.n_obs_steps),
        }
        self._action_queue: deque[Tensor] = deque(maxlen=self.config.n_action_steps)

    @property
    def inference_model(self) -> PointFlowMatchModel:
        """The policy's EMA weights when it keeps an EMA (LeRobot 0.4.4, 0.6), else its weights
        (on 0.7, a checkpoint's ``pretrained_model_ema/`` holds lerobot-train's EMA as those)."""
        return self.ema_model if self.ema_model is not None else self.model

    @torch.no_grad()
    def predict_action_chunk(
        self, batch: dict[str, Tensor], generator: torch.Generator | None = None
    ) -> Tensor:
        """Predict a chunk of ``horizon`` actions; the policy's state (its observation history)
        is left as it is, so calling it twice on one observation gives the same history.

        Args:
            batch: normalized observations (the pre-processor's output), either
                - the current frame: ``observation.state`` (B, S) and the cloud (B, N, C). Its
                  history is the frames ``select_action`` observed this episode followed by this
                  one. With none observed (a caller of this method alone, such as LeRobot 0.7's
                  chunk serving) the current frame stands for all ``n_obs_steps`` frames, as at
                  the first step of an episode: no motion is seen, so for ``n_obs_steps > 1``
                  such callers must pass a history (:meth:`chunk_inference_spec`);
                - a history: ``observation.state`` (B, T, S) and the cloud (B, T, N, C),
                  T = ``n_obs_steps``, oldest first, ``frame_stride`` dataset frames apart (a
                  training batch, or a caller keeping its own history).
            generator: optional RNG for the initial noise.
        Returns:
            (B, horizon, A) normalized actions.
        """
        state = batch.get(OBS_STATE)
        history = batch if state is not None and state.ndim == 3 else self._with_history(self._frame(batch))
        state, cloud = self._history(history)
        return self.inference_model.generate(state, cloud, self.config.num_inference_steps, generator)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], generator: torch.Generator | None = None) -> Tensor:
        """One frame in, one (B, A) normalized action out (receding horizon).

        Call it once per control tick: the frame joins the observation history here, and
        only here, so the history advances once per tick whether or not a chunk is predicted.

        Args:
            batch: the current frame, normalized: ``observation.state`` (B, S), cloud (B, N, C).
            generator: optional RNG for the initial noise of a new chunk.
        Returns:
            (B, A) normalized action.
        """
        frame = self._frame(batch)
        if not self._action_queue:
            chunk = self.predict_action_chunk(frame, generator)  # sees the history with this frame
            self._action_queue.extend(chunk[:, : self.config.n_action_steps].transpose(0, 1))
        else:
            self._check_continues(frame)
        populate_queues(self._queues, frame)
        return self._action_queue.popleft()

    def chunk_inference_spec(self):
        """LeRobot 0.7's contract with callers of :meth:`predict_action_chunk` alone
        (``lerobot-policy-server``, ``lerobot-rollout --inference.type=remote``).

        They pass the current observation once per chunk, never a history. With
        ``n_obs_steps=1`` that is all the policy needs: chunks of ``horizon`` actions, the
        first ``n_action_steps`` executed. With more frames the policy would see the current
        frame repeated (no motion) instead of the history it was trained on, so it is refused
        with the reason; LeRobot's default refuses it too, less specifically. Synchronous
        inference (``select_action`` every tick: ``lerobot-eval``, ``--inference.type=sync``)
        keeps the history.

        Returns:
            LeRobot's ``ChunkPolicySpec``.
        Raises:
            ValueError: ``n_obs_steps > 1``.
        """
        config = self.config
        if config.n_obs_steps != 1:
            raise ValueError(
                f"PointFlowMatch with n_obs_steps={config.n_obs_steps} conditions on its last "
                f"{config.n_obs_steps} observations, one control tick apart, but chunk serving passes only "
                "the current observation once per chunk. Use --inference.type=sync (select_action every "
                "tick), or train with --policy.n_obs_steps=1."
            )
        return compat.chunk_policy_spec(config.horizon, config.n_action_steps)

    # ------------------------------------------------------------------ helpers
    def _frame(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        """The current frame's state (B, S) and cloud (B, N, C), shapes checked."""
        key = self.config.pointcloud_key
        for k in (OBS_STATE, key):
            if k not in batch:
                raise KeyError(f"Observation has no '{k}'; its keys are {sorted(batch)}.")
        check_pointcloud(batch[key], self.config.point_dim, key, ndim=(3,), finite=False)
        if batch[OBS_STATE].ndim != 2:
            raise ValueError(f"'{OBS_STATE}' has shape {tuple(batch[OBS_STATE].shape)}, expected (B, S).")
        return {OBS_STATE: batch[OBS_STATE], key: batch[key]}

    def _with_history(self, frame: dict[str, Tensor]) -> dict[str, Tensor]:
        """The history ``select_action`` would have after observing ``frame``, without adding it.

        The last ``n_obs_steps - 1`` observed frames, then ``frame``; the oldest repeated when
        fewer were observed (LeRobot's ``populate_queues`` fills an episode's first step so).

        Args:
            frame: ``observation.state`` (B, S) and the cloud (B, N, C).
        Returns:
            The same keys as (B, n_obs_steps, ...) tensors, oldest first.
        """
        self._check_continues(frame)
        n_obs = self.config.n_obs_steps
        history = {}
        for key, value in frame.items():
            frames = [*(list(self._queues[key])[-(n_obs - 1) :] if n_obs > 1 else []), value]
            history[key] = torch.stack([frames[0]] * (n_obs - len(frames)) + frames, dim=1)
        return history

    def _check_continues(self, frame: dict[str, Tensor]) -> None:
        """Refuse a frame whose shapes (batch size, points) differ from the history's."""
        for key, value in frame.items():
            queue = self._queues[key]
            if queue and queue[-1].shape != value.shape:
                raise ValueError(
                    f"'{key}' has shape {tuple(value.shape)} but the observation history holds "
                    f"{tuple(queue[-1].shape)}: call policy.reset() at the start of every episode."
                )

    def _history(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
        """(B, T, S) state and (B, T, N, C) cloud from a history batch, shapes checked.

        No value is scanned (NaN, infinity): the pre-processor refused those, and a scan here
        would sync the device on every training step.
        """
        key, n_obs = self.config.pointcloud_key, self.config.n_obs_steps
        for k in (OBS_STATE, key):
            if k not in batch:
                raise KeyError(f"Batch has no '{k}'; its keys are {sorted(batch)}.")
        state, cloud = batch[OBS_STATE], batch[key]
        state_dim = self.config.robot_state_feature.shape[0]
        if state.ndim != 3 or state.shape[1:] != (n_obs, state_dim):
            raise ValueError(
                f"'{OBS_STATE}' has shape {tuple(state.shape)}, expected (B, n_obs_steps, S) = "
                f"(B, {n_obs}, {state_dim})."
            )
        if n_obs == 1 and cloud.ndim == 3:
            # LeRobot's datasets drop the time dim of a video feature (depth) read at one
            # timestamp, so a cloud built from depth arrives as (B, N, C) beside a (B, 1, S) state.
            cloud = cloud.unsqueeze(1)
        check_pointcloud(cloud, self.config.point_dim, key, ndim=(4,), finite=False)
        if cloud.shape[:2] != state.shape[:2]:
            raise ValueError(
                f"'{key}' has shape {tuple(cloud.shape)} but '{OBS_STATE}' has {tuple(state.shape)}: "
                "batch and time dimensions must match."
            )
        return state, cloud

    @classmethod
    def _load_as_safetensor(cls, model, model_file: str, map_location: str, strict: bool):
        """Load weights, failing loudly on a mismatch (LeRobot only logs missing keys).

        A checkpoint without EMA weights seeds the EMA from the trained weights; EMA weights
        are ignored when EMA is switched off. Where the policy keeps no EMA because
        lerobot-train has one (LeRobot 0.7), the EMA weights of a checkpoint saved by the
        policy's own EMA (0.4.4, 0.6) become the model's, since those are the ones that acted.
        """
        state = safetensors.torch.load_file(model_file, device=map_location)
        ema = {k[len("ema_model.") :]: v for k, v in state.items() if k.startswith("ema_model.")}
        if model.ema_model is None and ema and model.config.use_ema and not compat.POLICY_EMA:
            logging.info("Loading the policy's own EMA weights of %s as its weights.", model_file)
            state = {k: v for k, v in state.items() if not k.startswith(("model.", "ema_model."))}
            state.update({f"model.{k}": v for k, v in ema.items()})
        elif model.ema_model is None:
            state = {k: v for k, v in state.items() if not k.startswith("ema_model.")}
        elif not any(k.startswith("ema_model.") for k in state):
            logging.warning("Checkpoint has no EMA weights; starting the EMA from the trained weights.")
            state.update(
                {f"ema_model.{k[len('model.') :]}": v for k, v in state.items() if k.startswith("model.")}
            )
        # One check of keys and shapes before loading (torch would raise on a shape on its own).
        expected = model.state_dict()
        missing = [k for k in expected if k not in state]
        unexpected = [k for k in state if k not in expected]
        resized = [k for k, v in state.items() if k in expected and v.shape != expected[k].shape]
        if missing or unexpected or resized:
            problems = [
                *([f"missing {missing[:8]}{'...' if len(missing) > 8 else ''}"] if missing else []),
                *(
                    [f"unexpected {unexpected[:8]}{'...' if len(unexpected) > 8 else ''}"]
                    if unexpected
                    else []
                ),
                *(f"{k} is {tuple(state[k].shape)}, not {tuple(expected[k].shape)}" for k in resized[:4]),
            ]
            hint = " Were the architecture fields of config.json changed?"
            objective = model.config.objective
            if resized and objective.type == "cfm_so3" and objective.prediction_type == "sample":
                hint = (
                    " cfm_so3 with prediction_type='sample' predicts the clean rotation (rot6d); a "
                    "checkpoint of lerobot-pointflowmatch 0.1.0 from before that change, whose network "
                    "output an angular velocity there, must be trained again."
                )
            raise RuntimeError(
                f"Checkpoint {model_file} does not match this PointFlowMatch config: "
                f"{', '.join(problems)}.{hint}"
            )
        model.load_state_dict(state)
        model.to(map_location)
        return model

    # ---------------------------------------------------------------------- hub
    def generate_model_card(
        self, dataset_repo_id: str, model_type: str, license: str | None, tags: list[str] | None
    ) -> ModelCard:
        """The README.md that ``push_model_to_hub`` (lerobot-train's push) uploads.

        Replaces LeRobot's, whose template has no text for a plugin policy type and whose
        ``card.validate()`` posts to https://huggingface.co even when ``HF_ENDPOINT`` names
        another Hub; the Hub the card is pushed to validates its metadata with the commit.
        """
        config = self.config
        card_data = ModelCardData(
            license=license or "apache-2.0",
            library_name="lerobot",
            pipeline_tag="robotics",
            tags=sorted(set(tags or []) | {"robotics", "lerobot", model_type, "point-cloud"}),
            model_name=model_type,
            datasets=[dataset_repo_id],
        )
        features = {**(config.input_features or {}), **(config.output_features or {})}
        return ModelCard.from_template(
            card_data,
            template_str=MODEL_CARD_TEMPLATE,
            repo_id=config.repo_id or "<user>/<name>",
            dataset=dataset_repo_id,
            features=", ".join(f"`{k}` {tuple(f.shape)}" for k, f in features.items()),
            config=config,
            chunking=f"{config.horizon}, {config.n_obs_steps}, {config.n_action_steps}",
            widths=list(config.down_dims),
            license=card_data.license,
            parameters=f"{sum(p.numel() for p in self.model.parameters()) / 1e6:.2f} M",
        )


MODEL_CARD_TEMPLATE = """---
{{ card_data }}
---

# PointFlowMatch policy `{{ repo_id }}`

PointFlowMatch (Chisari et al., *Learning Robotic Manipulation Policies from Point Clouds
with Conditional Flow Matching*, CoRL 2024), from the `lerobot_policy_pointflowmatch` plugin
(not built into LeRobot). A PointNet encodes the last {{ config.n_obs_steps }} point clouds and
robot states; a conditional 1D U-Net trained by flow matching
(`{{ config.objective.type }}`) generates {{ config.horizon }} future actions of layout
`{{ config.action_layout }}` in {{ config.num_inference_steps }} integration steps
(`--policy.num_inference_steps` changes that at eval time).

Trained with `lerobot-train --policy.type=pointflowmatch` on `{{ dataset }}`.

| | |
|---|---|
| features | {{ features }} |
| horizon, frames in, actions run | {{ chunking }} |
| U-Net widths | {{ widths }} |
| parameters | {{ parameters }} |

## Use

Install the plugin (`pip install -e .` in a clone of lerobot-pointflowmatch), then:

```bash
lerobot-eval --policy.path={{ repo_id }} --env.type=panda_pointcloud --env.task=<task> \\
    --eval.n_episodes=10 --eval.batch_size=1 --policy.device=cpu
```

```python
import lerobot_pointflowmatch  # registers the policy type and its processor steps
from lerobot.policies.factory import make_pre_post_processors
from lerobot_pointflowmatch import PointFlowMatchPolicy

policy = PointFlowMatchPolicy.from_pretrained("{{ repo_id }}").eval()
pre, post = make_pre_post_processors(policy.config, pretrained_path="{{ repo_id }}")
action = post(policy.select_action(pre(observation)))
```

License: {{ license }}.
"""
