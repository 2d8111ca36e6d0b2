"""tests/xdist_groups.py: real-time tests share one xdist group, and so do the users of a shared
fixture (each xdist worker would otherwise set it up again)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tests.xdist_groups import (REALTIME, REALTIME_GROUP, SLOW_FIRST, assign_groups, hand_out_order, is_background,
                                is_realtime, same_worker_keys, shared_fixture_keys)

ROOT = Path(__file__).resolve().parent.parent


def test_realtime_tests_and_shared_fixture_users_are_grouped_and_the_rest_are_free():
    groups = assign_groups([
        ("a.py::free", False, []),
        ("a.py::fast_loop", True, []),
        ("b.py::reads_flight", False, ["tests/b::flight"]),
        ("b.py::also_reads_flight", False, ["tests/b::flight"]),
        ("c.py::plots", False, ["tests/c.py::figures"]),
    ])
    assert "a.py::free" not in groups
    assert groups["a.py::fast_loop"] == REALTIME_GROUP
    assert groups["b.py::reads_flight"] == groups["b.py::also_reads_flight"] == "tests/b::flight"
    assert groups["c.py::plots"] == "tests/c.py::figures"


def test_a_test_in_two_groups_joins_them_and_realtime_names_the_join():
    groups = assign_groups([
        ("x::reads_flight", False, ["f::flight"]),
        ("x::plots_it", False, ["f::flight", "f::figures"]),
        ("x::figures_only", False, ["f::figures"]),
        ("y::other", False, ["g::other"]),
        ("y::other_in_real_time", True, ["g::other"]),
    ])
    assert groups["x::reads_flight"] == groups["x::plots_it"] == groups["x::figures_only"]
    assert groups["y::other"] == groups["y::other_in_real_time"] == REALTIME_GROUP


def test_realtime_is_a_marker_or_a_listed_file_or_test():
    assert is_realtime("anything.py::t", ["parametrize", "realtime"])
    assert is_realtime("tests/crazyflie/test_swarm_link.py::test_x[4]", [])
    assert not is_realtime("tests/crazyflie/test_swarm_link_config.py::test_x", [])  # a prefix, not a file


def test_background_is_the_cpu_bound_tests_by_directory_or_file():
    assert is_background("tests/firmware/test_fuzz.py::test_fuzzing_finds_no_crash_and_no_stuck_motor")
    assert is_background("tests/simavr/test_link.py::test_x[1]")
    assert not is_background("tests/runtime/test_demo.py::test_x")
    assert not is_background("tests/firmware_extra/test_x.py::test_y")


def test_the_real_time_chain_is_handed_out_first_then_the_slow_files_in_order():
    ids = ["tests/study/test_design.py::test_a", f"{SLOW_FIRST[1]}::test_b", "tests/x.py::test_rt",
           f"{SLOW_FIRST[0]}::test_c"]
    groups = {"tests/x.py::test_rt": REALTIME_GROUP}
    ordered = sorted(ids, key=lambda i: hand_out_order(i, groups.get(i)))
    assert ordered == ["tests/x.py::test_rt", f"{SLOW_FIRST[0]}::test_c", f"{SLOW_FIRST[1]}::test_b",
                       "tests/study/test_design.py::test_a"]


def test_the_platformio_tests_share_a_worker_for_their_build_directories():
    assert same_worker_keys("tests/firmware/test_platformio.py::test_no_env_unflags_a_flag_it_sets")
    assert not same_worker_keys("tests/firmware/test_fuzz.py::test_fuzzing_finds_no_crash_and_no_stuck_motor")


@pytest.fixture(scope="module")
def shared_thing(tmp_path_factory):
    return tmp_path_factory.mktemp("shared")


def test_this_test_is_grouped_by_its_module_fixture_and_not_by_cheap_or_builtin_ones(request, shared_thing,
                                                                                   repo_root, tmp_path):
    keys = shared_fixture_keys(request.node._fixtureinfo.name2fixturedefs)
    assert keys == ["tests/test_xdist_groups.py::shared_thing"]
    marker = request.node.get_closest_marker("xdist_group")
    assert marker is not None and marker.args == ("tests/test_xdist_groups.py::shared_thing",)


def test_every_listed_realtime_entry_still_names_a_test():
    """A renamed or moved test must not silently leave the real-time group."""
    files = sorted({entry.split("::")[0] for entry in REALTIME})
    listed = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider",
                             "-m", "realtime", *files], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert listed.returncode == 0, listed.stdout[-3000:] + listed.stderr[-3000:]
    ids = [line for line in listed.stdout.splitlines() if "::" in line]
    unmatched = [entry for entry in REALTIME if not any(is_realtime(i, []) and
                                                        (i == entry or i.startswith(entry)) for i in ids)]
    assert not unmatched, f"REALTIME entries that name no test: {unmatched}"
