"""Opt-in speed-up of LeRobotDataset's multi-frame queries (LeRobot 0.4.4 and 0.6.x, ``datasets`` >= 4.4).

Why: a policy that asks for an action chunk (``delta_timestamps``) makes LeRobotDataset
read, per training sample, the chunk's rows of one column. LeRobot always sets a custom
format (``hf_transform_to_torch``), and since ``datasets`` 4.4 a column read on such a
dataset fetches and converts whole rows: every frame of the chunk has its point cloud
turned into a tensor and its images decoded, then thrown away (LeRobot issue #2895,
fixed upstream by PR #4314: lerobot 0.4.4 and 0.6.x have it, 0.7 reads single columns
itself, so there this does nothing). Reading single columns takes about 3x
less time per sample on a loaded 2-core machine (``benchmarks/bench_dataset.py``), so CPU
training waits less on its data loader.

The replacement reads each key from a ``select_columns`` view of the same table (a schema
projection, no copy) kept per dataset. Samples are identical (tested in
``tests/data/test_column_queries.py``). It is applied only when asked (``PFM_FAST_DATASET=1`` in
the environment when the plugin is imported, or :func:`enable_column_queries`), because it
changes a method of LeRobot's own class for every policy in the process, and only where
:func:`lerobot_pointflowmatch.compat.slow_chunk_query` names the slow method (the class that
owns it differs: ``LeRobotDataset`` in 0.4.4, ``DatasetReader`` in 0.6).
"""

from __future__ import annotations

import logging
import os

import torch

from lerobot_pointflowmatch import compat

ENV_VAR = "PFM_FAST_DATASET"

_original_query = None  # the slow _query_hf_dataset before enable_column_queries
_meta_attribute = "meta"  # where the patched class keeps the dataset's metadata


def _query_by_column(self, query_indices: dict[str, list[int]]) -> dict[str, torch.Tensor]:
    """LeRobot's ``_query_hf_dataset`` reading only the queried column of each key.

    Args:
        query_indices: key -> absolute frame indices (T of them).
    Returns:
        key -> the stacked frames, (T, *feature shape); video keys are left to LeRobot.
    """
    cache = self.__dict__.get("_pfm_column_views")
    if cache is None or cache[0] is not self.hf_dataset:  # the table was (re)loaded
        cache = self.__dict__["_pfm_column_views"] = (self.hf_dataset, {})
    views = cache[1]
    result = {}
    for key, absolute in query_indices.items():
        if key in getattr(self, _meta_attribute).video_keys:
            continue
        rows = (
            absolute
            if self._absolute_to_relative_idx is None
            else [self._absolute_to_relative_idx[i] for i in absolute]
        )
        if key not in views:
            views[key] = self.hf_dataset.select_columns([key])
        result[key] = torch.stack(views[key][rows][key])
    return result


def enable_column_queries() -> bool:
    """Route LeRobotDataset's multi-frame queries through per-column views; True if applied.

    Does nothing (and says so in the log) where LeRobot's own query already reads single
    columns (0.7). Calling it twice is harmless.
    """
    global _original_query, _meta_attribute
    target = compat.slow_chunk_query()
    if target is None:
        logging.info(
            "%s: lerobot %s already reads each chunk key from its own column; nothing to do.",
            ENV_VAR,
            compat.LEROBOT_VERSION,
        )
        return False
    owner, _meta_attribute = target
    if _original_query is None:
        _original_query = owner._query_hf_dataset
        owner._query_hf_dataset = _query_by_column
        logging.info("%s: %s reads each chunk key from its own column view", ENV_VAR, owner.__name__)
    return True


def disable_column_queries() -> None:
    """Put LeRobot's own ``_query_hf_dataset`` back."""
    global _original_query
    target = compat.slow_chunk_query()
    if target is not None and _original_query is not None:
        target[0]._query_hf_dataset = _original_query
        _original_query = None


def column_queries_enabled() -> bool:
    return _original_query is not None


def enable_from_environment() -> bool:
    """:func:`enable_column_queries` when ``PFM_FAST_DATASET`` is 1/true/yes (at plugin import)."""
    value = os.environ.get(ENV_VAR, "").strip().lower()
    if value in ("", "0", "false", "no"):
        return False
    if value not in ("1", "true", "yes"):
        raise ValueError(f"{ENV_VAR} must be 1 or 0 (true/false, yes/no), got {os.environ[ENV_VAR]!r}.")
    return enable_column_queries()
