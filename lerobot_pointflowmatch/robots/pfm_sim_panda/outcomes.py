"""Per-episode outcomes of the simulated robot: one JSON line per finished episode.

LeRobot's rollout and record loops do not report task success, so the robot writes it
(``--robot.outcomes_path``). Each line::

    {"run": "2026-12-24T10:00:00", "episode": 3, "task": "open_drawer", "seed": 3,
     "success": true, "steps": 57, "end": "success"}

``end`` is ``success`` (the task was solved), ``time_limit`` (``episode_length`` ticks passed) or
``interrupted`` (a new episode was started, or the robot disconnected, before either: a
``--dataset.episode_time_s`` or ``--duration`` that ran out, a key press). ``run`` tags the lines of
one robot connection, so one file can take several runs: :func:`summarize` reads the last.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

ENDS = ("success", "time_limit", "interrupted")


@dataclass(frozen=True)
class EpisodeOutcome:
    """How one episode went: ``steps`` control ticks taken, ``end`` one of :data:`ENDS`."""

    run: str
    episode: int
    task: str
    seed: int | None
    success: bool
    steps: int
    end: str


def append_outcome(path: Path, outcome: EpisodeOutcome) -> None:
    """Add one line to ``path`` (created with its folder), written through at once."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a") as file:
        file.write(json.dumps(asdict(outcome)) + "\n")


def read_outcomes(path: Path, run: str | None = "last") -> list[EpisodeOutcome]:
    """The outcomes in ``path``: of the ``last`` run in it (default), of the run named, or of
    every run (None)."""
    lines = [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
    outcomes = [EpisodeOutcome(**line) for line in lines]
    if run == "last":
        run = outcomes[-1].run if outcomes else None
        return [o for o in outcomes if o.run == run]
    return outcomes if run is None else [o for o in outcomes if o.run == run]


def summarize(path: Path, run: str | None = "last") -> dict:
    """``{"episodes": n, "successes": k, "success_rate": k / n}`` of :func:`read_outcomes`."""
    outcomes = read_outcomes(path, run)
    successes = sum(o.success for o in outcomes)
    return {
        "episodes": len(outcomes),
        "successes": successes,
        "success_rate": successes / len(outcomes) if outcomes else float("nan"),
    }
