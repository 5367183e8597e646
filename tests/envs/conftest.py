"""Fixtures for the simulated-Panda tests."""

from __future__ import annotations

import pytest
from _sim import Sim


@pytest.fixture
def sim() -> Sim:
    return Sim()


@pytest.fixture
def empty_sim() -> Sim:
    return Sim(with_box=False)
