"""The console scripts: pfm-synthetic and pfm-quickstart (the README's main job)."""

from __future__ import annotations

import json

import pytest

from lerobot_pointflowmatch import compat
from lerobot_pointflowmatch.scripts import make_synthetic, quickstart


def test_pfm_synthetic_writes_and_refuses_to_overwrite(tmp_path, capsys):
    root = tmp_path / "reach"
    make_synthetic.main(["--root", str(root), "--num-episodes", "2", "--points", "32"])
    assert "wrote 2 episodes, 48 frames" in capsys.readouterr().out
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["features"]["observation.pointcloud"]["shape"] == [32, 3]
    marker = root / "meta" / "info.json"
    before = marker.stat().st_mtime_ns
    with pytest.raises(SystemExit, match="already exists"):
        make_synthetic.main(["--root", str(root), "--num-episodes", "2", "--points", "32"])
    assert marker.stat().st_mtime_ns == before
    make_synthetic.main(["--root", str(root), "--num-episodes", "1", "--points", "32", "--overwrite"])
    assert json.loads(marker.read_text())["total_episodes"] == 1


def test_quickstart_refuses_existing_output_and_bad_arguments(tmp_path):
    (tmp_path / "keep.txt").write_text("user data")
    with pytest.raises(SystemExit, match="already exists"):
        quickstart.main(["--output-dir", str(tmp_path)])
    assert (tmp_path / "keep.txt").read_text() == "user data"
    with pytest.raises(SystemExit, match="unknown arguments"):
        quickstart.main(["--output-dir", str(tmp_path / "new"), "--dataset.root=x"])
    with pytest.raises(ValueError, match="Unknown task 'fold_laundry'"):
        quickstart.main(["--output-dir", str(tmp_path / "new"), "--task", "fold_laundry"])
    assert not (tmp_path / "new").exists()


@pytest.mark.slow
def test_quickstart_end_to_end_tiny(tmp_path, capsys):
    """The main job through the real CLIs (pfm-record, lerobot-train, lerobot-eval), tiny."""
    run = tmp_path / "run"
    quickstart.main(
        [
            "--output-dir", str(run),
            "--num-episodes", "2",
            "--points", "32",
            "--steps", "10",
            "--batch-size", "8",
            "--eval-episodes", "2",
            "--policy.horizon=8",
        ]
    )  # fmt: skip
    out = capsys.readouterr().out
    assert "open_drawer: success" in out and "checkpoint:" in out and "videos:" in out
    result = json.loads((run / "result.json").read_text())
    assert result["eval_episodes"] == 2 and 0.0 <= result["success_rate"] <= 1.0 and result["demos"] == 2
    model = run / "train" / "checkpoints" / "last" / "pretrained_model"
    assert (model / "model.safetensors").exists()
    # The evaluated checkpoint holds the EMA weights: lerobot-train's on LeRobot 0.7.
    ema = model.parent / compat.EMA_MODEL_DIR
    assert result["checkpoint"] == str(model if compat.POLICY_EMA else ema)
    assert ema.exists() != compat.POLICY_EMA
    assert json.loads((model / "config.json").read_text())["horizon"] == 8
    assert list((run / "eval" / "videos").rglob("*.mp4"))


def test_the_clis_we_run_render_in_one_thread_unless_the_user_says(monkeypatch):
    from lerobot_pointflowmatch.cli import cli_env

    monkeypatch.delenv("LP_NUM_THREADS", raising=False)
    env = cli_env(1)
    assert env["LP_NUM_THREADS"] == "0" and env["OMP_NUM_THREADS"] == "1"
    monkeypatch.setenv("LP_NUM_THREADS", "4")
    assert cli_env(1)["LP_NUM_THREADS"] == "4"
