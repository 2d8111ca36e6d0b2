"""swarmtouch plot: the paper's figures from a run directory."""

from __future__ import annotations

import os
import subprocess
import sys

import matplotlib.image
import pytest

from swarmtouch.runtime.plots import PlotError, main_axis, plot_run
from swarmtouch.runlog import RunLogWriter, load_run, new_run_dir

FIGURES = ["fig3_velocity_vs_impedance.png", "fig4_hand_goal_actual.png", "fig5_formation_snapshots.png",
           "fig6_distance_vs_velocity.png", "fig7_positions.png", "patterns.png"]


@pytest.fixture
def short_run(nominal_demo):
    return nominal_demo  # the shared demo flight (conftest)


def test_plot_draws_every_figure_of_the_paper(short_run, tmp_path):
    paths = plot_run(short_run.result.run_dir, tmp_path)
    assert sorted(p.name for p in paths) == sorted(FIGURES)
    for path in paths:
        image = matplotlib.image.imread(path)
        assert image.shape[0] > 200 and image.shape[1] > 400
        assert image.std() > 0.01, f"{path.name} is blank"
    assert main_axis(load_run(short_run.result.run_dir)) == "y"  # the sweep is along y, as in the paper


def test_plot_command_writes_into_the_run_directory(short_run):
    result = subprocess.run([sys.executable, "-m", "swarmtouch", "plot", str(short_run.result.run_dir), "--axis", "y"],
                            capture_output=True, text=True, timeout=120,
                            env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert result.returncode == 0, result.stdout + result.stderr
    assert sorted(p.name for p in (short_run.result.run_dir / "plots").iterdir()) == sorted(FIGURES)


def test_a_run_without_guidance_cannot_be_plotted_and_says_why(tmp_path):
    path = new_run_dir(tmp_path, "aborted")
    with RunLogWriter(path, ["t_s", "phase"], "") as log:
        log.event(0.0, "phase", name="preflight")
        log.tick([0.0, "preflight"])
    with pytest.raises(PlotError, match="no guidance ticks to plot .phases: preflight"):
        plot_run(path)
    result = subprocess.run([sys.executable, "-m", "swarmtouch", "plot", str(tmp_path / "nothing")],
                            capture_output=True, text=True, timeout=60,
                            env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert result.returncode == 2 and "not a SwarmTouch run directory" in result.stdout
