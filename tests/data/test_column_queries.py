"""PFM_FAST_DATASET: LeRobotDataset's table read with tensor columns (and, on 0.4.4 and 0.6, its
chunk queries by single columns) gives the same samples, dtypes included, on every supported
LeRobot line."""

from __future__ import annotations

import pytest
import torch

from lerobot_pointflowmatch import compat
from lerobot_pointflowmatch.data import column_queries
from lerobot_pointflowmatch.data.record import record_dataset

FPS = 10
DELTA_TIMESTAMPS = {
    "observation.state": [-0.1, 0.0],
    "observation.pointcloud": [-0.1, 0.0],
    "observation.images.front": [-0.1, 0.0],
    "action": [i / FPS for i in range(-1, 15)],  # runs past the episode's end: padded frames too
}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    root = tmp_path_factory.mktemp("column_queries") / "close_door"
    env = {"cameras": ("front",), "num_points": 32, "image_cameras": ("front",), "image_size": (32, 32)}
    record_dataset(root, "close_door", 2, env_kwargs=env, progress=False)
    return root


@pytest.fixture
def restore_lerobot():
    """LeRobot's own reads during the test (an earlier test's PointFlowMatch config turned ours
    on) and after it."""
    column_queries.disable_column_queries()
    yield
    column_queries.disable_column_queries()


def load(root, episodes=None):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(
        "local/pfm_close_door", root=root, episodes=episodes, delta_timestamps=DELTA_TIMESTAMPS
    )


def assert_same_sample(got: dict, expected: dict, index: int) -> None:
    """Same keys, and per key the same value (tensors: dtype, shape and every element)."""
    assert got.keys() == expected.keys()
    for key, value in expected.items():
        if isinstance(value, torch.Tensor):
            assert got[key].dtype == value.dtype, (index, key, got[key].dtype, value.dtype)
            assert got[key].shape == value.shape and torch.equal(got[key], value), (index, key)
        else:
            assert got[key] == value, (index, key)


@pytest.mark.parametrize("episodes", [None, [1]])  # [1]: absolute frame indices differ from rows
def test_column_queries_give_the_same_samples(recorded, restore_lerobot, episodes):
    dataset = load(recorded, episodes)
    picks = sorted({0, 1, len(dataset) // 2, len(dataset) - 2, len(dataset) - 1})
    before = [dataset[i] for i in picks]
    assert column_queries.enable_column_queries()
    assert column_queries.column_queries_enabled()
    fresh = load(recorded, episodes)
    assert table(fresh).format["type"] == column_queries.FORMAT_TYPE  # read the new way
    for dataset_now in (dataset, fresh):  # a dataset made before enabling, and one after
        for i, expected in zip(picks, before, strict=True):
            assert_same_sample(dataset_now[i], expected, i)
    assert before[-1]["action_is_pad"].any()  # the end of an episode was covered
    assert before[-1]["observation.images.front"].shape == (2, 3, 32, 32)


def table_owner(dataset):
    """What holds the table: 0.4.4's dataset itself, 0.6+'s reader."""
    return dataset if compat.LINE == "0.4" else dataset.reader


def table(dataset):
    return table_owner(dataset).hf_dataset


def test_a_reloaded_table_is_read_the_same_way(recorded, restore_lerobot):
    column_queries.enable_column_queries()
    dataset = load(recorded)
    first = dataset[3]["action"]
    # What LeRobot does after new episodes: 0.4.4's dataset reloads its table, 0.6+'s reader does.
    owner = table_owner(dataset)
    owner.hf_dataset = getattr(owner, compat.dataset_reads().loader)()
    assert owner.hf_dataset.format["type"] == column_queries.FORMAT_TYPE
    assert torch.equal(dataset[3]["action"], first)
    if compat.dataset_reads().chunk_query is not None:  # the single-column views follow the table
        assert owner.__dict__["_pfm_column_views"][0] is owner.hf_dataset


def test_the_formatter_reads_as_lerobots_transform(recorded, restore_lerobot):
    """Each numeric dtype LeRobot stores, scalars and arrays, beside columns it leaves to the
    transform: the same per-row values, dtypes and shapes from rows, batches and columns."""
    import datasets

    hf_transform_to_torch = table(load(recorded)).format["format_kwargs"]["transform"]  # LeRobot's
    features = datasets.Features(
        {
            "f64": datasets.Value("float64"),
            "i32": datasets.Value("int32"),
            "vec": datasets.Sequence(datasets.Value("float32"), length=3),
            "cloud": datasets.Array2D(shape=(4, 3), dtype="float32"),
            "flag": datasets.Value("bool"),
            "name": datasets.Value("string"),
        }
    )
    rows = 5
    values = {
        "f64": [0.1 * i + 1e-9 for i in range(rows)],  # not a float32: rounded as torch.tensor rounds
        "i32": list(range(-2, rows - 2)),
        "vec": [[i, i + 0.5, -i] for i in range(rows)],
        "cloud": [[[i + j / 7, j, -i] for j in range(4)] for i in range(rows)],
        "flag": [i % 2 == 0 for i in range(rows)],
        "name": [f"t{i}" for i in range(rows)],
    }
    lerobot_table = datasets.Dataset.from_dict(values, features=features)
    lerobot_table.set_transform(hf_transform_to_torch)
    ours = datasets.Dataset.from_dict(values, features=features)
    column_queries.enable_column_queries()  # registers the format
    column_queries.disable_column_queries()  # a table keeps it after
    ours.set_format(
        column_queries.FORMAT_TYPE,
        transform=hf_transform_to_torch,
        tensor_columns=["f64", "i32", "vec", "cloud"],
    )

    def same(got, expected, where):
        assert type(got) is type(expected), where
        if isinstance(expected, torch.Tensor):
            assert got.dtype == expected.dtype and got.shape == expected.shape, where
            assert torch.equal(got, expected), where
        elif isinstance(expected, list):
            assert len(got) == len(expected), where
            for g, e in zip(got, expected, strict=True):
                same(g, e, where)
        else:
            assert got == expected, where

    for query in (2, [3, 0, 3], slice(1, 4)):
        got, expected = ours[query], lerobot_table[query]
        assert list(got) == list(expected)
        for key in expected:
            same(got[key], expected[key], (query, key))
    for key in features:
        same(ours.select_columns([key])[[4, 1]][key], lerobot_table.select_columns([key])[[4, 1]][key], key)
    assert ours[[0, 1]]["f64"][1].dtype == torch.float32  # float64 comes out float32, as from lists


def test_switching_it_on_and_off(monkeypatch, restore_lerobot):
    reads = compat.dataset_reads()
    methods = {
        reads.loader: column_queries._load_with_tensor_columns,
        **({reads.chunk_query: column_queries._query_by_column} if reads.chunk_query else {}),
    }
    originals = {name: getattr(reads.owner, name) for name in methods}
    for off in ("", "0", "false", "No"):
        monkeypatch.setenv(column_queries.ENV_VAR, off)
        assert not column_queries.enable_from_environment()
        assert {name: getattr(reads.owner, name) for name in methods} == originals
    monkeypatch.setenv(column_queries.ENV_VAR, "maybe")
    with pytest.raises(ValueError, match="PFM_FAST_DATASET must be 1 or 0.*'maybe'"):
        column_queries.enable_from_environment()

    monkeypatch.setenv(column_queries.ENV_VAR, "1")
    assert column_queries.enable_from_environment() and column_queries.enable_column_queries()  # twice
    assert {name: getattr(reads.owner, name) for name in methods} == methods
    column_queries.disable_column_queries()
    assert {name: getattr(reads.owner, name) for name in methods} == originals
    assert not column_queries.column_queries_enabled()


def test_a_pointflowmatch_config_turns_it_on_unless_told_not_to(monkeypatch, restore_lerobot):
    from lerobot_pointflowmatch import PointFlowMatchConfig

    monkeypatch.setenv(column_queries.ENV_VAR, "0")
    PointFlowMatchConfig()
    assert not column_queries.column_queries_enabled()
    monkeypatch.delenv(column_queries.ENV_VAR)
    PointFlowMatchConfig()
    assert column_queries.column_queries_enabled()


# A spawned DataLoader worker (LeRobot 0.6+'s default start method): a fresh interpreter that
# unpickles the dataset and never imports the plugin unless the pickle makes it.
SPAWNED_WORKER = """
import pickle, sys
import torch
dataset = pickle.loads(sys.stdin.buffer.read())
from lerobot_pointflowmatch.data import column_queries
owner = getattr(dataset, "reader", dataset)  # what holds the table (0.6+: the reader)
torch.save(
    {"enabled": column_queries.column_queries_enabled(), "format": owner.hf_dataset.format["type"],
     "sample": dataset[5]},
    sys.argv[1],
)
"""


def test_a_spawned_worker_gets_the_column_queries(recorded, restore_lerobot, tmp_path):
    import os
    import pickle
    import subprocess
    import sys

    expected = load(recorded)[5]  # LeRobot's own read
    column_queries.enable_column_queries()
    blob = pickle.dumps(load(recorded))
    env = {k: v for k, v in os.environ.items() if k != column_queries.ENV_VAR}  # only the pickle enables it
    out = tmp_path / "worker.pt"
    subprocess.run([sys.executable, "-c", SPAWNED_WORKER, str(out)], input=blob, env=env, check=True)
    got = torch.load(out, weights_only=False)
    assert got["enabled"], "the unpickled dataset reads through LeRobot's own query"
    assert got["format"] == column_queries.FORMAT_TYPE
    assert_same_sample(got["sample"], expected, 5)

    column_queries.disable_column_queries()  # and LeRobot's own pickling is back
    assert "__reduce_ex__" not in vars(compat.dataset_reads().owner)
    assert pickle.loads(pickle.dumps(load(recorded)))[5]["action"].equal(expected["action"])
