"""The README's main job and the lecture report run end to end."""

import subprocess
import sys


def test_demo_runs_every_goal_as_planned_and_plots(tmp_path):
    result = subprocess.run([sys.executable, "-m", "trajectory_server", "demo", "--out",
                             str(tmp_path)], capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "every goal ended as planned, and the recording checks clean" in result.stdout
    assert "PASS" in result.stdout and list(tmp_path.glob("demo_*.mcap"))
    assert "lecture LSPB" in result.stdout and "preempted" in result.stdout
    assert (tmp_path / "demo_run.png").stat().st_size > 10_000


def test_lecture_report_prints_the_exact_values_and_plots(tmp_path):
    result = subprocess.run([sys.executable, "-m", "trajectory_server", "lecture", "--out",
                             str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    for value in ("0.467949", "1.498076", "0.716888", "-4.44444"):
        assert value in result.stdout
    assert len(list(tmp_path.glob("lecture_*.png"))) == 9
