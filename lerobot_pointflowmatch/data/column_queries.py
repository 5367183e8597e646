"""Opt-in speed-up of LeRobotDataset's reads (every supported LeRobot line).

Why: LeRobot's table turns every value it reads into Python lists first (its transform on
``datasets``' Python extraction: Arrow -> ``to_pylist`` -> ``torch.tensor``), which for a (N, 3)
cloud takes a fraction of a millisecond per frame, and a training sample reads its cloud at
several frames. On a CPU this made the data loader's worker a large share of a step, and its
work competes with the training threads for the cores. Two changes, same samples:

- **Tensor columns.** The table LeRobot loads gets :class:`TensorColumnsFormatter`: every
  numeric feature (float32/64, int32/64) is read Arrow -> NumPy -> tensor by ``datasets``' own
  torch formatter and handed back as LeRobot's transform hands it back (a list of per-row
  tensors, the same dtypes); the other columns (images, strings, language) keep LeRobot's
  transform. Every read of the table goes through it: the frame a sample is drawn at, the
  chunk's frames, 0.7's single-column views.
- **Single-column chunk queries** on 0.4.4 and 0.6: their multi-frame query fetches whole rows
  for a column (``datasets`` >= 4.4), so every frame of an action chunk had its cloud converted
  and its images decoded, then thrown away (LeRobot issue #2895, fixed upstream by PR #4314:
  0.7 reads single columns itself). The replacement reads each key from a view of its column.

Samples are identical, dtypes included (``tests/data/test_column_queries.py``);
``benchmarks/bench_dataset.py`` times both side by side. It wraps methods of LeRobot's own class
(the ones :func:`lerobot_pointflowmatch.compat.dataset_reads` names), so it is applied only where
PointFlowMatch is in play: when a PointFlowMatch config is made (:func:`enable_for_pointflowmatch`,
before lerobot-train loads its dataset), unless ``PFM_FAST_DATASET=0``; for every policy in the
process with ``PFM_FAST_DATASET=1`` (at plugin import); or by :func:`enable_column_queries`.
Tables loaded while it is on keep their format; the patch travels with a pickled dataset, so the
DataLoader workers LeRobot 0.6+ spawns read the same way.
"""

from __future__ import annotations

import logging
import os

import torch
from datasets.formatting import _register_formatter
from datasets.formatting.formatting import CustomFormatter
from datasets.formatting.torch_formatter import TorchFormatter

from lerobot_pointflowmatch import compat

ENV_VAR = "PFM_FAST_DATASET"
FORMAT_TYPE = "pfm_tensor_columns"  # the table format's name in ``datasets``' registry
# Feature dtypes whose torch-format read equals LeRobot's torch.tensor(list): floats come out
# float32 and integers int64 either way.
NUMERIC_DTYPES = frozenset({"float32", "float64", "int64", "int32"})

# While applied: where LeRobot reads its table, and its own methods that were replaced.
_patched: tuple[compat.DatasetReads, dict[str, object]] | None = None


class TensorColumnsFormatter(CustomFormatter):
    """LeRobot's table format, with ``tensor_columns`` read without Python lists.

    Those columns go through ``datasets``' torch formatter (Arrow -> NumPy -> one tensor per
    batch, floats as float32 and integers as int64, as ``torch.tensor`` makes them from lists)
    and come back as ``transform`` gives them back: a list of per-row tensors. Every other column
    goes through ``transform`` (LeRobot's ``hf_transform_to_torch``) on ``datasets``' Python
    extraction, as LeRobot's own format does.
    """

    def __init__(self, transform, tensor_columns=(), features=None, token_per_repo_id=None, **kwargs):
        super().__init__(transform, features=features, token_per_repo_id=token_per_repo_id, **kwargs)
        self.tensor_columns = frozenset(tensor_columns)
        self._as_tensors = TorchFormatter(features=features, token_per_repo_id=token_per_repo_id)

    def format_batch(self, pa_table) -> dict:
        names = pa_table.column_names
        tensors = [name for name in names if name in self.tensor_columns]
        if not tensors or pa_table.num_rows == 0:  # nothing to speed up: exactly LeRobot's read
            return super().format_batch(pa_table)
        others = [name for name in names if name not in self.tensor_columns]
        read = {
            name: _per_row(column)
            for name, column in self._as_tensors.format_batch(
                pa_table.select(tensors).combine_chunks()
            ).items()
        }
        if others:
            read |= super().format_batch(pa_table.select(others))
        return {name: read[name] for name in names}


def _per_row(column) -> list[torch.Tensor]:
    """One batch column of the torch formatter (a stacked tensor, or a list where rows differ
    in shape) as a list of per-row tensors."""
    return list(column.unbind(0)) if isinstance(column, torch.Tensor) else list(column)


def tensor_columns(metadata) -> tuple[str, ...]:
    """The numeric features of a dataset (``metadata``: its LeRobotDatasetMetadata)."""
    return tuple(key for key, feature in metadata.features.items() if feature.get("dtype") in NUMERIC_DTYPES)


def _with_tensor_columns(hf_dataset, metadata):
    """``hf_dataset`` (formatted with LeRobot's transform) switched to :class:`TensorColumnsFormatter`
    for the dataset's numeric features; a table formatted otherwise is left as it is."""
    format_ = hf_dataset.format
    transform = format_["format_kwargs"].get("transform")
    if format_["type"] != "custom" or transform is None:
        return hf_dataset
    hf_dataset.set_format(
        FORMAT_TYPE,
        columns=format_["columns"],
        output_all_columns=format_["output_all_columns"],
        transform=transform,
        tensor_columns=tensor_columns(metadata),
    )
    return hf_dataset


def _load_with_tensor_columns(self, *args, **kwargs):
    """LeRobot's table loader, its table then read through :class:`TensorColumnsFormatter`."""
    reads, originals = _patched
    return _with_tensor_columns(originals[reads.loader](self, *args, **kwargs), getattr(self, reads.meta))


def _column_view(self, key: str):
    """A single-column view of ``self.hf_dataset`` (its format kept), cached per table (a
    reloaded table gets new views)."""
    cache = self.__dict__.get("_pfm_column_views")
    if cache is None or cache[0] is not self.hf_dataset:
        cache = self.__dict__["_pfm_column_views"] = (self.hf_dataset, {})
    views = cache[1]
    if key not in views:
        views[key] = self.hf_dataset.select_columns([key])
    return views[key]


def _query_by_column(self, query_indices: dict[str, list[int]]) -> dict[str, torch.Tensor]:
    """0.4.4's and 0.6's ``_query_hf_dataset`` reading only the queried column of each key.

    Args:
        query_indices: key -> absolute frame indices (T of them).
    Returns:
        key -> the stacked frames, (T, *feature shape); video keys are left to LeRobot.
    """
    video_keys = getattr(self, _patched[0].meta).video_keys
    result = {}
    for key, absolute in query_indices.items():
        if key in video_keys:
            continue
        rows = (
            absolute
            if self._absolute_to_relative_idx is None
            else [self._absolute_to_relative_idx[i] for i in absolute]
        )
        result[key] = torch.stack(_column_view(self, key)[rows][key])
    return result


def _reduce_with_column_queries(self, protocol: int):
    """Pickle the patched class's instance as Python would, wrapped so that unpickling it
    applies the patch first.

    Why: LeRobot 0.6+ starts DataLoader workers with ``spawn``, a fresh interpreter that
    unpickles the dataset but never imports the plugin, so a patch made in the training
    process alone would leave every worker on LeRobot's slow path (and a table in this format
    unreadable there).
    """
    reconstruct, args, *rest = object.__reduce_ex__(self, protocol)
    return (_rebuild_with_column_queries, (reconstruct, args), *rest)


def _rebuild_with_column_queries(reconstruct, args):
    enable_column_queries()
    return reconstruct(*args)


def enable_column_queries() -> bool:
    """Read LeRobotDataset tables loaded from now on with tensor columns, and (0.4.4, 0.6) its
    multi-frame queries by single columns, in this process and in every process that unpickles
    one of its datasets; True when applied (calling it twice is harmless)."""
    global _patched
    if _patched is not None:
        return True
    _register_formatter(TensorColumnsFormatter, FORMAT_TYPE)
    reads = compat.dataset_reads()
    replacements = {reads.loader: _load_with_tensor_columns}
    if reads.chunk_query is not None:
        replacements[reads.chunk_query] = _query_by_column
    _patched = (reads, {name: getattr(reads.owner, name) for name in replacements})
    for name, replacement in replacements.items():
        setattr(reads.owner, name, replacement)
    reads.owner.__reduce_ex__ = _reduce_with_column_queries
    logging.info("%s: %s reads numeric columns as tensors", ENV_VAR, reads.owner.__name__)
    return True


def disable_column_queries() -> None:
    """Put LeRobot's own methods (and pickling) back. Tables already loaded keep their format,
    which reads the same samples."""
    global _patched
    if _patched is not None:
        reads, originals = _patched
        for name, original in originals.items():
            setattr(reads.owner, name, original)
        del reads.owner.__reduce_ex__
        _patched = None


def column_queries_enabled() -> bool:
    return _patched is not None


def _setting() -> bool | None:
    """``PFM_FAST_DATASET``: True (1/true/yes), False (0/false/no) or None (unset or empty)."""
    value = os.environ.get(ENV_VAR, "").strip().lower()
    if value == "":
        return None
    if value not in ("1", "true", "yes", "0", "false", "no"):
        raise ValueError(f"{ENV_VAR} must be 1 or 0 (true/false, yes/no), got {os.environ[ENV_VAR]!r}.")
    return value in ("1", "true", "yes")


def enable_from_environment() -> bool:
    """:func:`enable_column_queries` for every policy when ``PFM_FAST_DATASET`` is 1/true/yes (at
    plugin import)."""
    return enable_column_queries() if _setting() else False


def enable_for_pointflowmatch() -> bool:
    """:func:`enable_column_queries` unless ``PFM_FAST_DATASET`` is 0/false/no: called when a
    PointFlowMatch config is made, which lerobot-train does before it loads the dataset."""
    return False if _setting() is False else enable_column_queries()
