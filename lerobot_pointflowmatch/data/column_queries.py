"""Opt-in speed-up of LeRobotDataset's multi-frame queries (every supported LeRobot line).

Why: a policy that asks for an action chunk (``delta_timestamps``) makes LeRobotDataset
read, per training sample, the chunk's rows of its columns, and its point-cloud datasets
make that read the data loader's main cost on a CPU:

- LeRobot 0.4.4 and 0.6 read a column of a dataset with a custom format
  (``hf_transform_to_torch``) by fetching and converting whole rows (``datasets`` >= 4.4):
  every frame of the chunk has its point cloud turned into a tensor and its images decoded,
  then thrown away (LeRobot issue #2895, fixed upstream by PR #4314: 0.7 reads single
  columns itself);
- every line converts a numeric column through Python lists (Arrow -> ``to_pylist`` ->
  ``torch.tensor``), which for a (N, 3) cloud per frame takes milliseconds a frame.

The replacement reads each numeric key from a ``select_columns`` view of the same table in
``datasets``' torch format (Arrow -> NumPy -> tensor, no Python lists), kept per dataset; other
keys (images, strings) keep LeRobot's own path. Samples are identical, dtypes included (tested
in ``tests/data/test_column_queries.py``); ``benchmarks/bench_dataset.py`` times both side by
side. It is applied only when asked (``PFM_FAST_DATASET=1`` in the environment when the plugin
is imported, or :func:`enable_column_queries`), because it changes a method of LeRobot's own
class for every policy in the process: the one :func:`lerobot_pointflowmatch.compat.slow_chunk_query`
names (0.4.4's ``LeRobotDataset._query_hf_dataset``, 0.6's ``DatasetReader._query_hf_dataset``,
0.7's ``DatasetReader._column_view``). The patch travels with a pickled dataset, so the
DataLoader workers LeRobot 0.6+ spawns use it too. The frame a sample is drawn at (LeRobot's
own full-row read) is left as LeRobot reads it.
"""

from __future__ import annotations

import logging
import os

import torch

from lerobot_pointflowmatch import compat

ENV_VAR = "PFM_FAST_DATASET"
# Feature dtypes whose torch-format read equals LeRobot's torch.tensor(list): floats come out
# float32 and integers int64 either way.
NUMERIC_DTYPES = frozenset({"float32", "float64", "int64", "int32"})

_patched: tuple[type, str, object] | None = None  # (class, method, LeRobot's own) while applied
_meta_attribute = "meta"  # where the patched class keeps the dataset's metadata


def _column_view(self, key: str, as_tensors: bool):
    """A single-column view of ``self.hf_dataset``, in ``datasets``' torch format
    (``as_tensors``) or with LeRobot's own transform, cached per table (a reloaded table gets
    new views)."""
    cache = self.__dict__.get("_pfm_column_views")
    if cache is None or cache[0] is not self.hf_dataset:
        cache = self.__dict__["_pfm_column_views"] = (self.hf_dataset, {})
    views = cache[1]
    if (key, as_tensors) not in views:
        view = self.hf_dataset.select_columns([key])
        views[key, as_tensors] = view.with_format("torch") if as_tensors else view
    return views[key, as_tensors]


def _is_numeric(self, key: str) -> bool:
    feature = getattr(self, _meta_attribute).features.get(key)
    return feature is not None and feature.get("dtype") in NUMERIC_DTYPES


def _query_by_column(self, query_indices: dict[str, list[int]]) -> dict[str, torch.Tensor]:
    """0.4.4's and 0.6's ``_query_hf_dataset`` reading only the queried column of each key.

    Args:
        query_indices: key -> absolute frame indices (T of them).
    Returns:
        key -> the stacked frames, (T, *feature shape); video keys are left to LeRobot.
    """
    result = {}
    for key, absolute in query_indices.items():
        if key in getattr(self, _meta_attribute).video_keys:
            continue
        rows = (
            absolute
            if self._absolute_to_relative_idx is None
            else [self._absolute_to_relative_idx[i] for i in absolute]
        )
        if _is_numeric(self, key):
            result[key] = _column_view(self, key, as_tensors=True)[rows][key]
        else:  # LeRobot's transform on a view of that column alone
            result[key] = torch.stack(_column_view(self, key, as_tensors=False)[rows][key])
    return result


def _column_view_as_tensors(self, key: str):
    """0.7's ``DatasetReader._column_view``: numeric columns in torch format, others LeRobot's."""
    if _is_numeric(self, key):
        return _column_view(self, key, as_tensors=True)
    return _patched[2](self, key)


def _reduce_with_column_queries(self, protocol: int):
    """Pickle the patched class's instance as Python would, wrapped so that unpickling it
    applies the patch first.

    Why: LeRobot 0.6+ starts DataLoader workers with ``spawn``, a fresh interpreter that
    unpickles the dataset but never imports the plugin, so a patch made in the training
    process alone would leave every worker on LeRobot's slow path.
    """
    reconstruct, args, *rest = object.__reduce_ex__(self, protocol)
    return (_rebuild_with_column_queries, (reconstruct, args), *rest)


def _rebuild_with_column_queries(reconstruct, args):
    enable_column_queries()
    return reconstruct(*args)


def enable_column_queries() -> bool:
    """Route LeRobotDataset's multi-frame queries through per-column tensor views, in this
    process and in every process that unpickles one of its datasets; True when applied (calling
    it twice is harmless)."""
    global _patched, _meta_attribute
    if _patched is not None:
        return True
    owner, method, _meta_attribute = compat.slow_chunk_query()
    replacement = _query_by_column if method == "_query_hf_dataset" else _column_view_as_tensors
    _patched = (owner, method, getattr(owner, method))
    setattr(owner, method, replacement)
    owner.__reduce_ex__ = _reduce_with_column_queries
    logging.info("%s: %s.%s reads numeric columns as tensors", ENV_VAR, owner.__name__, method)
    return True


def disable_column_queries() -> None:
    """Put LeRobot's own method (and pickling) back."""
    global _patched
    if _patched is not None:
        owner, method, original = _patched
        setattr(owner, method, original)
        del owner.__reduce_ex__
        _patched = None


def column_queries_enabled() -> bool:
    return _patched is not None


def enable_from_environment() -> bool:
    """:func:`enable_column_queries` when ``PFM_FAST_DATASET`` is 1/true/yes (at plugin import)."""
    value = os.environ.get(ENV_VAR, "").strip().lower()
    if value in ("", "0", "false", "no"):
        return False
    if value not in ("1", "true", "yes"):
        raise ValueError(f"{ENV_VAR} must be 1 or 0 (true/false, yes/no), got {os.environ[ENV_VAR]!r}.")
    return enable_column_queries()
