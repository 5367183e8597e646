"""PFM_FAST_DATASET: LeRobotDataset's chunk queries through per-column tensor views give the
same samples, dtypes included, on every supported LeRobot line."""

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
    for dataset_now in (dataset, fresh):  # a dataset made before enabling, and one after
        for i, expected in zip(picks, before, strict=True):
            assert_same_sample(dataset_now[i], expected, i)
    assert before[-1]["action_is_pad"].any()  # the end of an episode was covered
    assert before[-1]["observation.images.front"].shape == (2, 3, 32, 32)


def test_the_views_follow_a_reloaded_table(recorded, restore_lerobot):
    column_queries.enable_column_queries()
    dataset = load(recorded)
    first = dataset[3]["action"]
    # What LeRobot does after new episodes: 0.4.4's dataset reloads its table, 0.6+'s reader does.
    owner = dataset if compat.LINE == "0.4" else dataset.reader
    reload = owner.load_hf_dataset if compat.LINE == "0.4" else owner._load_hf_dataset
    owner.hf_dataset = reload()
    assert torch.equal(dataset[3]["action"], first)
    assert owner.__dict__["_pfm_column_views"][0] is owner.hf_dataset


def test_switching_it_on_and_off(monkeypatch, restore_lerobot):
    owner, method, _ = compat.slow_chunk_query()
    original = getattr(owner, method)
    for off in ("", "0", "false", "No"):
        monkeypatch.setenv(column_queries.ENV_VAR, off)
        assert not column_queries.enable_from_environment()
        assert getattr(owner, method) is original
    monkeypatch.setenv(column_queries.ENV_VAR, "maybe")
    with pytest.raises(ValueError, match="PFM_FAST_DATASET must be 1 or 0.*'maybe'"):
        column_queries.enable_from_environment()

    monkeypatch.setenv(column_queries.ENV_VAR, "1")
    assert column_queries.enable_from_environment() and column_queries.enable_column_queries()  # twice
    replacement = getattr(owner, method)
    assert replacement is not original and replacement in (
        column_queries._query_by_column,
        column_queries._column_view_as_tensors,
    )
    column_queries.disable_column_queries()
    assert getattr(owner, method) is original and not column_queries.column_queries_enabled()


# A spawned DataLoader worker (LeRobot 0.6+'s default start method): a fresh interpreter that
# unpickles the dataset and never imports the plugin unless the pickle makes it.
SPAWNED_WORKER = """
import pickle, sys
import torch
dataset = pickle.loads(sys.stdin.buffer.read())
from lerobot_pointflowmatch.data import column_queries
torch.save({"enabled": column_queries.column_queries_enabled(), "sample": dataset[5]}, sys.argv[1])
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
    assert_same_sample(got["sample"], expected, 5)

    column_queries.disable_column_queries()  # and LeRobot's own pickling is back
    owner, _, _ = compat.slow_chunk_query()
    assert "__reduce_ex__" not in vars(owner)
    assert pickle.loads(pickle.dumps(load(recorded)))[5]["action"].equal(expected["action"])
