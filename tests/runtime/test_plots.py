"""swarmtouch plot: the paper's figures from a run directory."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import matplotlib.image
import pytest

from swarmtouch.runtime.plots import PlotError, main_axis, plot_run
from swarmtouch.runlog import RunLogWriter, load_run, new_run_dir

FIGURES = ["fig3_velocity_vs_impedance.png", "fig4_hand_goal_actual.png", "fig5_formation_snapshots.png",
           "fig6_distance_vs_velocity.png", "fig7_positions.png", "patterns.png"]


@pytest.fixture(scope="module")
def short_run(nominal_demo):
    """The session's nominal demo flight (conftest): plotting only reads it, so no flight of its own
    (a flight costs ~20 s of the suite)."""
    return nominal_demo


def test_plot_draws_every_figure_of_the_paper(short_run, tmp_path):
    paths = plot_run(short_run.result.run_dir, tmp_path)
    assert sorted(p.name for p in paths) == sorted(FIGURES)
    for path in paths:
        image = matplotlib.image.imread(path)
        assert image.shape[0] > 200 and image.shape[1] > 400
        assert image.std() > 0.01, f"{path.name} is blank"
    assert main_axis(load_run(short_run.result.run_dir)) == "y"  # the sweep is along y, as in the paper


@pytest.fixture(scope="module")
def plotted_by_the_command(short_run, tmp_path_factory):
    """``swarmtouch plot RUN --axis y --style paper --dpi 100`` on a copy of the flight (the shared
    flight stays as it was), run once: its result and the run directory."""
    run_dir = tmp_path_factory.mktemp("plot_command") / short_run.result.run_dir.name
    shutil.copytree(short_run.result.run_dir, run_dir, ignore=shutil.ignore_patterns("plots"))
    result = subprocess.run([sys.executable, "-m", "swarmtouch", "plot", str(run_dir), "--axis", "y",
                             "--style", "paper", "--dpi", "100"], capture_output=True, text=True, timeout=120,
                            env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    return result, run_dir


def test_plot_command_writes_into_the_run_directory(plotted_by_the_command):
    result, run_dir = plotted_by_the_command
    assert result.returncode == 0, result.stdout + result.stderr
    assert sorted(p.name for p in (run_dir / "plots").iterdir()) == sorted(FIGURES)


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


# ---------------------------------------------------------------------------------- publication output

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tests.figure_files import pdf_vector_facts  # noqa: E402
from swarmtouch.figures import FigureOptionError, FigureOptions  # noqa: E402
from swarmtouch.runtime import compare_plots, plots  # noqa: E402

STEMS = [name[:-len(".png")] for name in FIGURES]


@pytest.fixture(scope="module")
def paper_figures(short_run, tmp_path_factory):
    """Every figure in paper style, PNG, PDF and SVG at 300 dpi, drawn once for the tests that read them."""
    out = tmp_path_factory.mktemp("paper_figures")
    options = FigureOptions(("png", "pdf", "svg"), dpi=300, style="paper")
    return out, plot_run(short_run.result.run_dir, out, options=options)


def test_paper_style_writes_every_figure_in_three_formats_at_ieee_sizes(paper_figures):
    tmp_path, paths = paper_figures
    assert sorted(p.name for p in paths) == sorted(f"{s}.{f}" for s in STEMS for f in ("png", "pdf", "svg"))
    for stem in STEMS:
        two_columns = stem in ("fig5_formation_snapshots", "patterns")
        width_in = 7.16 if two_columns else 3.5
        png = matplotlib.image.imread(tmp_path / f"{stem}.png")
        assert png.shape[1] == round(width_in * 300), stem  # exactly the column width at 300 dpi
        assert png.std() > 0.01, f"{stem}.png is blank"
        facts = pdf_vector_facts(tmp_path / f"{stem}.pdf")
        assert facts["pages"] == 1
        assert facts["size_pt"][0] == pytest.approx(width_in * 72, abs=0.5), stem
        assert facts["images"] == [], f"{stem}.pdf has raster images: {facts['images']}"
        assert facts["fonts"] and all(kind == "/FontFile2" for _, kind in facts["fonts"]), facts["fonts"]
        assert "time" in facts["text"] or "[m]" in facts["text"], stem  # text is text, not a picture of it
        assert "Fig." not in facts["text"], f"{stem} has a 'Fig. N' title burned in"
        svg = (tmp_path / f"{stem}.svg").read_text()
        assert svg.startswith("<?xml") and "<image" not in svg and "<path" in svg
        assert "<text" not in svg  # glyphs as paths: shows the same without the font


def test_the_pdf_check_sees_a_raster_image(tmp_path):
    fig, ax = plt.subplots()
    ax.imshow(np.random.default_rng(1).random((20, 30)))
    fig.savefig(tmp_path / "raster.pdf")
    plt.close(fig)
    assert len(pdf_vector_facts(tmp_path / "raster.pdf")["images"]) == 1


def test_png_resolution_follows_dpi(plotted_by_the_command, paper_figures):
    result, run_dir = plotted_by_the_command
    assert result.returncode == 0, result.stdout + result.stderr
    small = matplotlib.image.imread(run_dir / "plots" / "fig4_hand_goal_actual.png")  # --dpi 100
    large = matplotlib.image.imread(paper_figures[0] / "fig4_hand_goal_actual.png")  # the same figure at 300 dpi
    assert (small.shape[1], large.shape[1]) == (350, 1050)


@pytest.mark.parametrize("bad", [dict(formats=("jpg",)), dict(formats=()), dict(dpi=10), dict(style="poster"),
                                 dict(formats=("png", "png"))])
def test_bad_figure_options_are_refused(bad):
    with pytest.raises(FigureOptionError):
        FigureOptions(**bad)


def _draw(run, draw, axis="y"):
    fig, ax = plt.subplots()
    draw(run, axis, ax, plots.default_window(run))
    return fig, ax


@pytest.mark.parametrize("draw, right_unit", [(plots.fig3, "impedance term y [m]"),
                                              (plots.fig6, "distance cf1-cf4 along y [m]")])
def test_fig3_and_fig6_have_one_axis_per_unit(short_run, draw, right_unit):
    fig, ax = _draw(short_run.run, draw)
    try:
        assert len(fig.axes) == 2
        assert ax.get_ylabel() == "hand velocity y [m/s]" and fig.axes[1].get_ylabel() == right_unit
        assert len(ax.lines) == 1 and len(fig.axes[1].lines) == 1  # each quantity on its own axis
        assert [t.get_text() for t in ax.get_legend().get_texts()][1:]  # both lines in one legend
        assert ax.get_title() == "" and fig.get_suptitle() == ""
    finally:
        plt.close(fig)


def test_fig5_shares_equal_axes_and_draws_links_and_the_hand_velocity(short_run):
    run = short_run.run
    fig, axes = plt.subplots(1, 3, sharey=True)
    try:
        plots.fig5(run, "y", axes, plots.default_window(run))
        assert len({ax.get_xlim() for ax in axes}) == 1 and len({ax.get_ylim() for ax in axes}) == 1
        for ax in axes:
            assert ax.get_aspect() == 1.0
            x0, x1 = ax.get_xlim()
            y0, y1 = ax.get_ylim()
            assert x1 - x0 == pytest.approx(y1 - y0)
            edges = [line for line in ax.lines if line.get_linestyle() in ("-", ":")]
            assert len(edges) == len(plots.links(run)) == 5  # rhombus: hand-cf1, cf1-cf2, cf1-cf3, cf2-cf4, cf3-cf4
            assert len(ax.collections) >= 4  # drones, goals, hand, velocity arrow
        labels = [t.get_text() for t in fig.legends[0].get_texts()]
        assert labels == ["link to the hand", "link", "drone", "goal", "hand", "hand velocity x 0.5 s"]
    finally:
        plt.close(fig)
    assert sorted(plots.links(run)) == sorted([("cf1", "hand"), ("cf2", "cf1"), ("cf3", "cf1"), ("cf4", "cf2"),
                                               ("cf4", "cf3")])


def test_obstacles_are_drawn_only_when_there_are_some():
    fig, ax = plt.subplots()
    try:
        assert plots.draw_obstacles(ax, [], ("x", "y")) == 0 and not ax.patches
        assert plots.draw_obstacles(ax, [{"center_m": [0.5, 0.2], "radius_m": 0.1}], ("x", "y")) == 1
        (circle,) = ax.patches
        assert circle.center == (0.5, 0.2) and circle.radius == 0.1
        assert ax.get_legend_handles_labels()[1] == ["obstacle"]
    finally:
        plt.close(fig)


def test_default_window_is_guidance_without_the_still_tail(short_run):
    run = short_run.run
    w = plots.default_window(run)
    t = run.column("t_s")
    phases = run.column("phase")
    assert set(phases[w.mask]) == {"guidance"}
    speed = np.sqrt(sum(np.nan_to_num(run.column(f"hand_v{a}_mps")) ** 2 for a in "xyz"))
    moving = (phases == "guidance") & (speed > plots.HAND_STILL_MPS)
    assert t[w.mask][-1] <= t[moving][-1] + plots.SETTLE_S + 0.05
    assert t[w.mask][0] == w.t0_s == t[phases == "guidance"][0]


def test_from_to_crop_on_the_guidance_clock(short_run, tmp_path):
    run = short_run.run
    w = plots.time_window(run, -1.0, 2.0)
    shown = run.column("t_s")[w.mask] - w.t0_s
    assert shown[0] == pytest.approx(-1.0, abs=0.05) and shown[-1] == pytest.approx(2.0, abs=0.05)
    assert "takeoff" in set(run.column("phase")[w.mask])  # before guidance: the approach is shown
    with pytest.raises(plots.PlotError, match="must end after it starts"):
        plots.time_window(run, 3.0, 1.0)
    with pytest.raises(plots.PlotError, match="no ticks from 500 s"):
        plots.time_window(run, 500.0, 600.0)
    fig, ax = _draw(run, plots.fig7)
    plt.close(fig)
    result = subprocess.run([sys.executable, "-m", "swarmtouch", "plot", str(short_run.result.run_dir), "--from", "4",
                             "--to", "2", "--out", str(tmp_path)], capture_output=True, text=True, timeout=120,
                            env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert result.returncode == 2 and "cannot plot: --from 4 --to 2: the window must end after it starts" in result.stdout


def test_every_marker_of_the_pattern_timeline_is_in_its_legend(short_run):
    run = short_run.run
    fig, ax = plt.subplots()
    try:
        plots.pattern_timeline(run, ax, plots.default_window(run))
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert "glove: pattern started" in labels and "glove: pattern ended (finished, preempted, stopped)" in labels
        sent = {e["pattern"] for e in run.events_of("pattern")}
        assert {f"sent: {p}" for p in sent} <= set(labels)
        markers = {line.get_marker() for line in ax.lines if line.get_marker() not in (None, "None", "")}
        legend_markers = {h.get_marker() for h in ax.get_legend().legend_handles if hasattr(h, "get_marker")}
        assert markers <= legend_markers
    finally:
        plt.close(fig)


def test_compare_overlays_several_runs(short_run, tmp_path):
    first = tmp_path / "20260101-000000-glove"
    second = tmp_path / "20260101-000100-no-glove"
    for target in (first, second):
        shutil.copytree(short_run.result.run_dir, target, ignore=shutil.ignore_patterns("plots"))
    result = subprocess.run([sys.executable, "-m", "swarmtouch", "plot", str(first), str(second), "--compare",
                             "--format", "png,pdf"], capture_output=True, text=True, timeout=180,
                            env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert result.returncode == 0, result.stdout + result.stderr
    out = first / "plots" / "compare"
    assert sorted(p.name for p in out.iterdir()) == sorted(f"{s}.{f}" for s in compare_plots.COMPARE_STEMS for f in ("png", "pdf"))
    text = pdf_vector_facts(out / "compare_fig6_distance_vs_velocity.pdf")["text"]
    assert "glove" in text and "no-glove" in text  # one legend entry per run, named after the run
    with pytest.raises(plots.PlotError, match="at least two"):
        compare_plots.plot_compare([first])
    with pytest.raises(plots.PlotError, match="one per run"):
        compare_plots.plot_compare([first, second], labels=["a"])
