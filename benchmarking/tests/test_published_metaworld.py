"""The published Meta-World numbers the 50-task report sets beside ours
(pfm_benchmark/data/metaworld_published.json): DP3's Table XVIII per task, its group means and
the one-step flow policies' group means. The per-task values must give back the group means
the papers print, and every task must be one of Meta-World v3's 50."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

DATA = Path(__file__).resolve().parents[1] / "pfm_benchmark" / "data" / "metaworld_published.json"
GROUP_SIZES = {"easy": 28, "medium": 11, "hard": 6, "very hard": 5}


@pytest.fixture(scope="module")
def published() -> dict:
    return json.loads(DATA.read_text())


@pytest.mark.parametrize("method", ["dp3", "diffusion_policy"])
def test_per_task_values_give_the_published_group_means(published, method):
    tasks = published["dp3"]
    groups: dict[str, list[float]] = {}
    for entry in tasks.values():
        groups.setdefault(entry["group"], []).append(entry[method][0])
    assert {g: len(v) for g, v in groups.items()} == GROUP_SIZES
    printed = published["group_means"][method]["published_table_I"]
    for group, values in groups.items():
        assert round(sum(values) / len(values), 1) == pytest.approx(printed[group], abs=0.051)
    mean50 = sum(sum(v) for v in groups.values()) / 50
    assert mean50 == pytest.approx(published["group_means"][method]["all50_recomputed"], abs=0.01)


def test_the_tasks_are_metaworlds_fifty(published):
    from lerobot_pointflowmatch.envs.metaworld.tasks import TASKS

    assert sorted(published["dp3"]) == sorted(TASKS)
