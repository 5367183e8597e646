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
            got = dataset_now[i]
            assert got.keys() == expected.keys()
            for key, value in expected.items():
                if isinstance(value, torch.Tensor):
                    assert got[key].dtype == value.dtype, (i, key, got[key].dtype, value.dtype)
                    assert got[key].shape == value.shape and torch.equal(got[key], value), (i, key)
                else:
                    assert got[key] == value, (i, key)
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
