"""Shared pytest configuration for SwarmTouch."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
BUILD = ROOT / "build"


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The repository root."""
    return ROOT


@pytest.fixture(scope="session", autouse=True)
def children_get_no_terminal():
    """Processes the tests start read /dev/null, not the developer's terminal.

    ``swarmtouch run`` and ``demo`` put a terminal on stdin into cbreak mode for the flight keys
    (and give it back on exit); a test that SIGKILLs one would leave the developer's terminal in
    that mode. Tests that want a terminal give the process a pty of their own.
    """
    import os

    try:
        saved = os.dup(0)
    except OSError:  # no stdin at all
        yield
        return
    devnull = os.open(os.devnull, os.O_RDONLY)
    os.dup2(devnull, 0)
    os.close(devnull)
    try:
        yield
    finally:
        os.dup2(saved, 0)
        os.close(saved)



@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Give real-time tests the ``realtime`` marker and an ``xdist_group`` to every test that must
    share a worker (tests/xdist_groups.py says which and why); xdist reads it after this hook."""
    from tests.xdist_groups import assign_groups, hand_out_order, is_realtime, same_worker_keys, shared_fixture_keys

    described = []
    for item in items:
        realtime = is_realtime(item.nodeid, (m.name for m in item.iter_markers()))
        if realtime and item.get_closest_marker("realtime") is None:
            item.add_marker(pytest.mark.realtime)
        fixtureinfo = getattr(item, "_fixtureinfo", None)
        keys = shared_fixture_keys(fixtureinfo.name2fixturedefs) if fixtureinfo is not None else []
        keys += same_worker_keys(item.nodeid)
        described.append((item.nodeid, realtime, keys))
    groups = assign_groups(described)
    for item in items:
        group = groups.get(item.nodeid)
        if group is not None and item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(group))
    if os.environ.get("PYTEST_XDIST_WORKER"):  # every worker sorts alike, so collections still match
        items.sort(key=lambda item: hand_out_order(item.nodeid, groups.get(item.nodeid)))


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--cpu-log", metavar="PATH", default=None,
                     help="append one line per test to PATH: node id, CPU seconds (the test's process and the "
                          "children it waited for), wall seconds, xdist worker, nice value (to see where the CPU goes)")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None):
    """Under xdist, run realtime tests one at a time at high priority and BACKGROUND tests at low
    priority (tests/xdist_groups.py); with ``--cpu-log``, account each test's CPU."""
    import resource
    import time

    from tests.xdist_groups import BACKGROUND_NICE, REALTIME_NICE, is_background

    worker = os.environ.get("PYTEST_XDIST_WORKER")
    realtime_lock = _realtime_lock(item) if worker else None
    niced = None
    if worker and (realtime_lock is not None or is_background(item.nodeid)):
        niced = os.getpriority(os.PRIO_PROCESS, 0)  # this thread's; its children inherit it
        try:
            os.setpriority(os.PRIO_PROCESS, 0, REALTIME_NICE if realtime_lock is not None else
                           max(niced, BACKGROUND_NICE))
        except OSError:  # may not raise priority here: the realtime test runs at the usual one
            pass
    nice = os.getpriority(os.PRIO_PROCESS, 0)
    log = item.config.getoption("--cpu-log")
    if log:
        usage = [resource.getrusage(who) for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)]
        cpu0, wall0 = sum(u.ru_utime + u.ru_stime for u in usage), time.monotonic()
    try:
        yield
    finally:
        if realtime_lock is not None:
            realtime_lock.close()  # releases the flock
        if niced is not None:
            try:
                os.setpriority(os.PRIO_PROCESS, 0, niced)
            except OSError:  # not allowed to raise priority again: the worker stays background
                pass
        if log:
            usage = [resource.getrusage(who) for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)]
            cpu_s = sum(u.ru_utime + u.ru_stime for u in usage) - cpu0
            with open(log, "a", encoding="utf-8") as out:
                out.write(f"{item.nodeid}\t{cpu_s:.2f}\t{time.monotonic() - wall0:.2f}\t{worker or '-'}\t{nice}\n")


_realtime_fixtures_set_up: set[str] = set()


def _realtime_lock(item: pytest.Item):
    """Under xdist, hold the run's realtime lock (an flock shared by all workers) for a test in the
    realtime group, or for the test that sets up a REALTIME_FIXTURES flight in this worker."""
    import fcntl
    import tempfile

    from tests.xdist_groups import REALTIME_FIXTURES, REALTIME_GROUP

    group = item.get_closest_marker("xdist_group")
    fixtures = set(getattr(item, "fixturenames", ())) & REALTIME_FIXTURES - _realtime_fixtures_set_up
    if not fixtures and not (group is not None and group.args == (REALTIME_GROUP,)):
        return None
    _realtime_fixtures_set_up.update(fixtures)
    run_id = getattr(item.config, "workerinput", {}).get("testrunuid", "run")
    handle = open(Path(tempfile.gettempdir()) / f"swarmtouch-realtime-{run_id}.lock", "a")
    fcntl.flock(handle, fcntl.LOCK_EX)
    return handle
