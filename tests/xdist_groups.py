"""Which tests must share an xdist worker when ``make test`` runs them in parallel.

``make test`` runs pytest-xdist with ``--dist loadgroup``: tests with the same ``xdist_group``
run on one worker, one after the other; every other test goes wherever a worker is free.
Two kinds of tests get a group here (tests/conftest.py applies it, so test files stay as
they are):

- **realtime**: tests that assert real-time behaviour (80 Hz streams without loss, link-loss
  timeouts of 0.4-0.5 s, latency and rate bounds, how long a close takes) or drive Chromium.
  They share the group ``realtime``, so two of them never run at the same time (and a test that
  sets up a REALTIME_FIXTURES flight elsewhere takes the same cross-worker lock); last session
  ``-n 4`` with no groups failed three of them (80 Hz stream, silent-drone detection, the
  standalone simulator's truth stream) at load 11. Mark new ones ``@pytest.mark.realtime``
  or list their path in ``REALTIME``.
- **shared fixtures**: a module-, package- or session-scoped fixture is set up once per
  worker that needs it, so the tests reading one shared demo flight (``nominal_demo``, ~20 s)
  or one PlatformIO CI step (``ci_step``, ~30 s) keep to one worker, or each worker would fly
  or build it again. Fixtures that are cheap to repeat (``CHEAP_SHARED``) do not group.

A test in both kinds (or using two shared fixtures) joins everything into one group, named
``realtime`` when any part is.
"""

from __future__ import annotations

from typing import Iterable, Mapping, Sequence

REALTIME_GROUP = "realtime"

# Node-id prefixes (a file, or a file::test) of the real-time tests that are not marked.
REALTIME: tuple[str, ...] = (
    "tests/crazyflie/test_swarm_link.py",  # 80 Hz without loss, silent drone within 0.4 s
    "tests/crazyflie/test_cli_sim_swarm.py::test_standalone_simulator_streams_its_truth_to_another_process",
    "tests/crazyflie/test_link_close.py",  # closing 3 links < 0.6 s
    "tests/console/test_console_browser.py",  # Chromium; landed <= 5 s after the click
    "tests/runtime/test_foxglove_live.py",  # /scene rate bounds, land within 1 s
    "tests/runtime/test_fault_matrix.py",  # loop latency max < 100 ms through each fault
    "tests/glove_link/test_link_commands.py::test_play_returns_immediately_while_the_glove_does_not_answer",
    # guidance ticks and latencies measured through two host processes (87.9 % of latencies
    # finite against > 90 % beside three other workers, clean-clone CI 15:13 UTC)
    "tests/crazyflie/test_link_hosts.py::test_the_demo_flies_to_completion_with_its_links_in_two_link_host_processes",
)

# CPU-bound tests with no real-time assertion (compilers, the fuzzer, simavr, lockstep
# simulations): under xdist their worker thread runs at nice BACKGROUND_NICE while they run, and
# so does every process they start, so they fill the cores the real-time flights leave idle
# instead of taking the CPU from them.
BACKGROUND: tuple[str, ...] = (
    "tests/firmware",  # PlatformIO CI step (~45 CPU-s cold), 20 s fuzz, native and UNO builds
    "tests/simavr",  # the UNO binary in simavr (simulated time)
    "tests/crazyflie/test_sim_dynamics.py",  # lockstep
    "tests/study/test_analysis.py",
    "tests/study/test_statistics.py",
)
BACKGROUND_NICE = 10
# The realtime tests (and the REALTIME_FIXTURES flights) run at this priority where the worker
# may raise it (root, CAP_SYS_NICE; elsewhere they stay at 0): the flights beside them on the
# other workers must not starve their 80 Hz loops, simulators and worlds (the slow files at
# -n 4, load 3-15: the 80 Hz stream test failed in 3 of 3 runs without it, passed with it).
REALTIME_NICE = -5

# Files whose tests are long (real-time flights of 10-26 s, the PlatformIO CI step, the fuzzer),
# measured with --durations=0 on main (issue 19). Under xdist they are handed out first, after
# the real-time group (the longest chain): a long test handed out last would run alone at the
# end while the other workers idle. Only the order depends on this list.
SLOW_FIRST: tuple[str, ...] = (
    "tests/firmware/test_platformio.py",
    "tests/runtime/test_demo.py",
    "tests/runtime/test_fault_matrix.py",
    "tests/crazyflie/test_link_hosts.py",
    "tests/runtime/test_recorded_hands.py",
    "tests/runtime/test_rehearsal.py",
    "tests/firmware/test_fuzz.py",
    "tests/runtime/test_flight_hands.py",
    "tests/runtime/test_crazyflies_yaml.py",
    "tests/runtime/test_glove_supply.py",
    "tests/runtime/test_demo_obstacles.py",
    "tests/runtime/test_battery_flight.py",
    "tests/runtime/test_approach_flight.py",
    "tests/console/test_console_guarded.py",
    "tests/runtime/test_flight_keys.py",
    "tests/study/test_run.py",
    "tests/simavr/test_patterns.py",
)

# Shared fixtures that fly in real time for tests that assert its timing (test_demo: the nominal
# flight's loop latency and tick log). Their readers (20 tests, the plots ~40 CPU-s) would make
# the realtime chain ~65 s longer, so instead the test that sets the fixture up takes the
# realtime lock: it waits while a realtime test runs, and no realtime test starts meanwhile.
REALTIME_FIXTURES = frozenset({"nominal_demo"})

# Files whose tests share state outside a fixture and so must share a worker.
SAME_WORKER_FILES: tuple[str, ...] = (
    "tests/firmware/test_platformio.py",  # every test sets up and uses build/pio-core and build/pio-cache
)

# Shared fixtures that are cheap to set up once per worker (a make that is up to date, a flag).
CHEAP_SHARED = frozenset({"repo_root", "children_get_no_terminal", "cflib_drivers", "emulator_path",
                          "artifacts"})

_SHARED_SCOPES = frozenset({"session", "package", "module", "class"})


def is_realtime(nodeid: str, marker_names: Iterable[str]) -> bool:
    """True for a test marked ``realtime`` or listed in :data:`REALTIME`."""
    return "realtime" in set(marker_names) or _listed(nodeid, REALTIME)


def _listed(nodeid: str, prefixes: Iterable[str]) -> bool:
    return any(nodeid == p or nodeid.startswith(p + "/") or nodeid.startswith(p + "::") or nodeid.startswith(p + "[")
               for p in prefixes)


def is_background(nodeid: str) -> bool:
    """True for a CPU-bound test listed in :data:`BACKGROUND`."""
    return _listed(nodeid, BACKGROUND)


def hand_out_order(nodeid: str, group: str | None) -> tuple[int, int]:
    """Sort key (stable) for xdist's hand-out: the real-time group, then SLOW_FIRST in its
    order, then the rest in collection order."""
    if group == REALTIME_GROUP:
        return (0, 0)
    for position, prefix in enumerate(SLOW_FIRST):
        if _listed(nodeid, (prefix,)):
            return (1, position)
    return (2, 0)


def assign_groups(tests: Sequence[tuple[str, bool, Iterable[str]]]) -> dict[str, str]:
    """Group name per test id, for the tests that need one.

    Parameters
    ----------
    tests
        ``(nodeid, realtime, shared_fixture_keys)`` per test; a key names one shared fixture
        definition (its defining directory or module and its name).

    Returns
    -------
    dict
        nodeid -> group, only for tests in a group; tests joined through any common key (or
        through ``realtime``) get the same name.
    """
    parent: dict[str, str] = {}

    def find(key: str) -> str:
        parent.setdefault(key, key)
        while parent[key] != key:
            parent[key] = parent[parent[key]]
            key = parent[key]
        return key

    def union(a: str, b: str) -> None:
        ra, rb = find(a), find(b)
        if ra != rb:
            if rb == REALTIME_GROUP or (ra != REALTIME_GROUP and (len(rb), rb) < (len(ra), ra)):
                ra, rb = rb, ra  # "realtime" (else the shortest key: the widest fixture) names the group
            parent[rb] = ra

    keys_of: dict[str, list[str]] = {}
    for nodeid, realtime, shared in tests:
        keys = ([REALTIME_GROUP] if realtime else []) + sorted(set(shared))
        if keys:
            keys_of[nodeid] = keys
            for key in keys[1:]:
                union(keys[0], key)
    return {nodeid: find(keys[0]) for nodeid, keys in keys_of.items()}


def same_worker_keys(nodeid: str) -> list[str]:
    """The group key of a test in :data:`SAME_WORKER_FILES` (its file), else none."""
    return [f for f in SAME_WORKER_FILES if _listed(nodeid, (f,))]


def shared_fixture_keys(name2fixturedefs: Mapping[str, Sequence[object]]) -> list[str]:
    """Keys of the shared fixtures a test uses (from pytest's ``item._fixtureinfo``)."""
    keys = []
    for name, defs in name2fixturedefs.items():
        if not defs:
            continue
        fixturedef = defs[-1]  # the definition in effect for this test
        scope = getattr(fixturedef, "scope", "function")
        baseid = getattr(fixturedef, "baseid", "")
        if scope in _SHARED_SCOPES and baseid and name not in CHEAP_SHARED:
            keys.append(f"{baseid}::{name}")
    return keys
