"""The link's own upkeep of the glove (issue 15): the config's custom patterns defined at connect
and again after a restart, and the glove's supply voltage watched against the config's threshold."""

from __future__ import annotations

import logging
import time

import pytest

from swarmtouch import cli
from swarmtouch.links.glove.config import parse_glove_config
from swarmtouch.paramsets import ConfigError
from swarmtouch.links.glove.patterns import load_custom_patterns

from tests.glove_link.glove_helpers import expected_timeline, run_fed, serial_settings, timeline, wait_until

PATTERNS = """
[[patterns]]
slot = 2
name = "pulse"
steps = [
    { fingers = [1, 5], level = "high", duration_ms = 60, gap_ms = 20 },
    { fingers = [3], level = "low", duration_ms = 40, gap_ms = 0 },
]
"""


@pytest.fixture
def pattern_file(tmp_path):
    path = tmp_path / "patterns.toml"
    path.write_text(PATTERNS)
    return path


def _plays_custom2(link, glove, steps) -> None:
    mark, t0 = glove.mark(), glove.now_ms()
    assert link.play("custom2").wait(5.0).ok
    run_fed(link, glove, 300)
    assert timeline(glove.motor_events(mark)) == expected_timeline(steps, t0)


def test_custom_patterns_of_the_config_survive_a_glove_restart(restarting_glove, make_proxy, make_link, pattern_file):
    """A flight-style session: the link built from a [glove] table with `patterns`, as the runtime
    builds it; the glove's firmware restarts mid-way (new process behind the same host port)."""
    (pattern,) = load_custom_patterns(pattern_file)
    proxy = make_proxy(restarting_glove.current)
    restored = []
    link = make_link(serial_settings(proxy.port, patterns=str(pattern_file)), on_link_restored=restored.append)
    _plays_custom2(link, restarting_glove.current, pattern.steps)  # defined by connect(), nobody else
    restarted = restarting_glove.restart(proxy)
    wait_until(lambda: restored, what="the restart")
    _plays_custom2(link, restarted, pattern.steps)
    counters = link.counters()
    assert counters.glove_restarts == 1 and counters.custom_uploads == 2 and counters.nacks == {}


def test_custom_patterns_are_defined_again_after_the_link_came_back(stepped_glove, make_proxy, make_link,
                                                                    pattern_file, tmp_path):
    (pattern,) = load_custom_patterns(pattern_file)
    proxy = make_proxy(stepped_glove, link_path=tmp_path / "ttyGLOVE")
    link = make_link(serial_settings(str(tmp_path / "ttyGLOVE"), patterns=str(pattern_file), link_timeout_ms=600,
                                     probe_period_ms=200))
    proxy.cut()
    wait_until(lambda: not link.is_up, what="the link loss")
    proxy.restore()
    wait_until(lambda: link.is_up, timeout_s=10.0, what="the link back")
    wait_until(lambda: link.counters().custom_uploads == 2, what="the second upload")
    _plays_custom2(link, stepped_glove, pattern.steps)


def test_a_pattern_file_the_glove_cannot_take_is_refused_before_connecting(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('[[patterns]]\nslot = 9\nsteps = [{ fingers = [1], level = "low" }]\n')
    with pytest.raises(ConfigError, match=r"glove\.patterns: .*bad\.toml.*slot"):
        parse_glove_config(serial_settings("/dev/null", patterns=str(path)))
    with pytest.raises(ConfigError, match=r"glove\.patterns: cannot read"):
        parse_glove_config(serial_settings("/dev/null", patterns=str(tmp_path / "missing.toml")))


@pytest.mark.parametrize("value, message", [
    (-1, "must be 0 \\(no warning\\) or 1800..5500, got -1"), (1000, ".*or 1800..5500, got 1000"),
    (6000, ".*or 1800..5500, got 6000"), (True, "must be a whole number, got True"),
    (4500.0, "must be a whole number, got 4500.0"), ("4500", "must be a whole number, got '4500'"),
])
def test_supply_warning_outside_what_an_uno_runs_on_is_refused(value, message):
    with pytest.raises(ConfigError, match=rf"^glove\.supply_warning_mv: {message}"):
        parse_glove_config(serial_settings("/dev/null", supply_warning_mv=value))


def test_a_low_supply_warns_once_per_dip(stepped_glove, make_proxy, make_link, caplog):
    proxy = make_proxy(stepped_glove)
    low = []
    link = make_link(serial_settings(proxy.port, supply_warning_mv=4500, supply_check_period_ms=100),
                     on_supply_low=low.append)
    assert link.status().supply_mv == 5000 and not link.supply_low
    with caplog.at_level(logging.WARNING, logger="swarmtouch.links.glove"):
        stepped_glove.set_supply_mv(4210)
        wait_until(lambda: low, what="the supply warning")
        time.sleep(0.5)  # several more Status polls below the threshold
        assert low == [4210] and link.supply_low and link.supply_mv == 4210
        stepped_glove.set_supply_mv(4550)  # back above, but inside the hysteresis: still low
        wait_until(lambda: link.supply_mv == 4550, what="the next Status")
        assert link.supply_low
        stepped_glove.set_supply_mv(4800)
        wait_until(lambda: not link.supply_low, what="the recovery")
        stepped_glove.set_supply_mv(4300)
        wait_until(lambda: len(low) == 2, what="the second dip")
    assert low == [4210, 4300] and link.counters().supply_warnings == 2
    assert sum("below supply_warning_mv = 4500" in r.getMessage() for r in caplog.records) == 2


def test_glove_status_prints_the_supply_and_says_when_it_is_low(stepped_glove, tmp_path, capsys):
    assert cli.main(["glove", "status", "--port", stepped_glove.port]) == 0
    assert "supply: 5.00 V\n" in capsys.readouterr().out
    stepped_glove.set_supply_mv(4100)
    config = tmp_path / "glove.toml"
    config.write_text(f'[glove]\nport = "{stepped_glove.port}"\nsupply_warning_mv = 4500\n')
    assert cli.main(["glove", "status", "--config", str(config)]) == 0
    assert "supply: 4.10 V  LOW: below supply_warning_mv = 4500" in capsys.readouterr().out
