"""``swarmtouch sim replay-flight`` through the CLI, on a flight folder and on the ROS bag."""

from __future__ import annotations

import re

from tests.crazyflie.flights_data import BAG_FLIGHT, flights_dir

from swarmtouch.cli import main


def test_replay_flight_prints_rms_per_axis_and_writes_the_plot(tmp_path, capsys):
    plot = tmp_path / "replay.png"
    code = main(["sim", "replay-flight", str(flights_dir() / BAG_FLIGHT / "recording.bag"),
                 "--drone", "cf2", "--plot", str(plot)])
    out = capsys.readouterr().out
    assert code == 0, out
    row = next(line for line in out.splitlines() if line.startswith("cf2"))
    x, y, z, xy, lag = (float(v) for v in re.findall(r"\d+\.\d+", row)[:5])
    assert xy < lag and z < 2.0 and abs(xy - (x * x + y * y) ** 0.5) < 0.02
    assert "cf1" not in out.split("drone", 1)[1]
    assert plot.stat().st_size > 20_000 and plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_replay_flight_refuses_what_is_not_a_flight(tmp_path, capsys):
    assert main(["sim", "replay-flight", str(tmp_path / "nowhere")]) == 2
    assert "no such file or folder" in capsys.readouterr().err
    assert main(["sim", "replay-flight", str(tmp_path)]) == 2
    assert "cfN_setpoint.csv" in capsys.readouterr().err
    assert main(["sim", "replay-flight", str(flights_dir() / BAG_FLIGHT), "--drone", "cf9"]) == 2
    assert "no drone cf9" in capsys.readouterr().err
