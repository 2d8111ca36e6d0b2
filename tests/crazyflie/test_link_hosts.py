"""Link hosts over Zenoh on loopback: the runtime's link, hosts owning drones, and both safety paths.

Hosts run in this process (threads; own Zenoh sessions) except in the test that starts
``swarmtouch link-host`` as a separate process joining over TCP, as another machine would.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from swarmtouch.links.crazyflie import HostedSwarmLink, SwarmLinkConfig, open_swarm_link
from swarmtouch.links.crazyflie.config import LinkHostSpec, host_assignment, resolve_hosts
from swarmtouch.links.crazyflie.hosts import wire
from swarmtouch.links.crazyflie.hosts.core import LinkHostCore
from swarmtouch.links.crazyflie.hosts.host import LinkHost
from swarmtouch.paramsets import ConfigError, from_mapping

ROOT = Path(__file__).resolve().parents[2]


# ---------------------------------------------------------------------------- pure core
def test_core_lands_once_when_the_runtime_is_silent_past_the_timeout():
    core = LinkHostCore(state_period_s=0.05)
    assert core.tick(0.0).hello and not core.tick(0.1).hello and core.tick(0.25).hello
    core.assign(1.0, lost_runtime_timeout_s=0.5)
    assert core.tick(1.0).state and not core.tick(1.01).state
    core.heard(1.4)
    assert not core.tick(1.89).land_all
    actions = core.tick(1.91)
    assert actions.land_all and actions.silent_s == pytest.approx(0.51)
    assert not core.tick(2.5).land_all and core.runtime_lost
    core.heard(2.6)          # it came back: the next silence lands again
    assert not core.tick(2.7).land_all and not core.runtime_lost
    assert core.tick(3.2).land_all


def test_core_waiting_for_a_runtime_never_lands():
    core = LinkHostCore()
    assert not any(core.tick(t).land_all for t in np.arange(0, 10, 0.1))
    core.assign(0.0, lost_runtime_timeout_s=0.5)
    core.release()
    assert not core.tick(100.0).land_all


# ---------------------------------------------------------------------------- config
def test_hosts_spread_drones_evenly_and_tables_name_them():
    uris = [f"udp://127.0.0.1:{19850 + i}" for i in range(10)]
    spread = host_assignment(SwarmLinkConfig(hosts=4), (), uris)
    assert [ix for _, _, ix in spread] == [[0, 1], [2, 3, 4], [5, 6], [7, 8, 9]]
    names = [f"cf{i}" for i in range(10)]
    cfg = from_mapping(SwarmLinkConfig, {"host": [{"name": "radio1", "drones": ["cf0", 1, uris[2]], "remote": True},
                                                  {"name": "radio2", "drones": list(range(3, 10))}]}, "swarm_link")
    resolved = resolve_hosts(cfg, names, uris)
    assert resolved.host[0] == LinkHostSpec("radio1", (0, 1, 2), True)


@pytest.mark.parametrize("table, message", [
    ({"hosts": 2, "host": [{"name": "a", "drones": [0, 1]}]}, "swarm_link.hosts: give either"),
    ({"host": [{"name": "a", "drones": ["cf0", "cf0", "cf1"]}]}, "swarm_link.host[0].drones: drone 'cf0' is already"),
    ({"host": [{"name": "a", "drones": ["cf9"]}]}, "swarm_link.host[0].drones: 'cf9' is no drone"),
    ({"host": [{"name": "a", "drones": ["cf0"]}]}, "swarm_link.host: drones ['cf1'] are on no host"),
    ({"lost_runtime_timeout_s": 0.05}, "swarm_link.lost_runtime_timeout_s"),
])
def test_bad_host_tables_get_one_line_naming_the_key(table, message):
    with pytest.raises(ConfigError) as err:
        resolve_hosts(from_mapping(SwarmLinkConfig, table, "swarm_link"), ["cf0", "cf1"], ["udp://a:1", "udp://a:2"])
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


# ---------------------------------------------------------------------------- over Zenoh
def remote_config(endpoint: str, groups: list[list[int]], **overrides) -> SwarmLinkConfig:
    # Generous timeouts where a test is not about them: runtime and hosts share this process (one
    # GIL), and a loaded 2-core box stalled it past 0.5 s.
    # QUICK_LINK's landings and preflight: no test here judges them.
    from tests.runtime.runtime_testkit import QUICK_LINK

    settings = dict(connect_timeout_s=10.0, estimator_settle_timeout_s=10.0, host_start_timeout_s=20.0,
                    lost_runtime_timeout_s=2.0, lost_host_timeout_s=2.0, **QUICK_LINK)
    return SwarmLinkConfig(listen=endpoint, host=tuple(LinkHostSpec(f"h{k}", tuple(g), True) for k, g in enumerate(groups)),
                           **{**settings, **overrides})


@pytest.fixture
def hosted(make_swarm):
    """(swarm, link, hosts): a simulated swarm, a HostedSwarmLink and in-process hosts owning its drones."""
    started: list = []

    def make(n_drones: int, groups: list[list[int]], **overrides):
        swarm = make_swarm(n_drones)
        endpoint = wire.free_loopback_endpoint()
        link = HostedSwarmLink(swarm.uris, remote_config(endpoint, groups, **overrides))
        hosts = [LinkHost(f"h{k}", [endpoint]) for k in range(len(groups))]
        started.append((link, hosts))
        for h in hosts:
            h.start()
        link.connect()
        return swarm, link, hosts

    yield make
    for link, hosts in started:
        try:
            link.close()
        finally:
            for h in hosts:
                h.stop()


def stream_for(link, swarm, goals, seconds, *, tick=False):
    for _ in range(int(seconds * 80)):
        if tick:  # as the runtime streams: one message per host and tick
            link.send_tick({"positions_m": goals}, {"positions_m": swarm.states().pos_m})
        else:
            link.send_setpoints(goals)
            link.send_extpos(swarm.states().pos_m)
        time.sleep(1 / 80)


def test_hosts_fly_their_drones_with_one_message_per_host_and_kind(hosted):
    swarm, link, hosts = hosted(4, [[0, 1], [2, 3]])
    assert link.report.connected == (0, 1, 2, 3)
    assert sorted(f["uri"] for f in link.firmware) == sorted(swarm.uris)   # read by the hosts, for versions.json
    sent = {h.name: 0 for h in link._hosts}
    publish = link._send

    def counting(h, message):
        sent[h.name] += message["op"] == "stream"
        return publish(h, message)

    link._send = counting
    link.preflight()
    link.takeoff(0.5, 1.0)
    goals = swarm.config.start_positions_m().copy()
    goals[:, 2] = 0.7
    stream_for(link, swarm, goals, 2.5)
    assert sent == {"h0": 400, "h1": 400}  # 200 ticks x (setpoints + extpos), whatever the drone count
    assert swarm.states().pos_m[:, 2] == pytest.approx(0.7, abs=0.1), [h.lost_runtime_events for h in hosts]
    time.sleep(0.2)
    tele = link.telemetry()
    assert sorted(tele) == [0, 1, 2, 3] and all(abs(t.pos_m[2] - 0.7) < 0.15 and t.age_s < 2.0 for t in tele.values())
    counters = link.counters()
    # A starved sender thread may replace a queued setpoint by the next (counted, not lost).
    assert all(c.setpoints_sent + c.stream_superseded >= 190 and c.send_errors == 0 for c in counters), counters
    assert {d.phase for d in link.drones} == {"airborne"}
    link.land_all()
    time.sleep(0.5)
    assert swarm.states().on_ground.all() and not swarm.states().crashed.any()
    # Heartbeats flowed from the connect call on: no host ever thought the runtime lost.
    assert [h.lost_runtime_events for h in hosts] == [0, 0]


def test_a_tick_goes_to_each_host_as_one_message_with_its_setpoints_and_extpos(hosted):
    swarm, link, hosts = hosted(4, [[0, 1], [2, 3]])
    kinds = {h.name: [] for h in link._hosts}
    publish = link._send

    def recording(h, message):
        if message["op"] == "stream":
            kinds[h.name].append(message["kind"])
        return publish(h, message)

    link._send = recording
    link.takeoff(0.5, 1.0)
    goals = swarm.config.start_positions_m().copy()
    goals[:, 2] = 0.7
    before = link.counters()
    for _ in range(160):
        assert link.send_tick({"positions_m": goals}, {"positions_m": swarm.states().pos_m}) == (4, 4)
        time.sleep(1 / 80)
    assert link.send_tick(None, {"positions_m": swarm.states().pos_m[2:], "indices": [2, 3]}) == (0, 2)
    time.sleep(0.3)
    assert kinds == {"h0": ["tick"] * 160, "h1": ["tick"] * 161}  # one message per host and tick
    assert swarm.states().pos_m[:, 2] == pytest.approx(0.7, abs=0.1)
    for b, c in zip(before, link.counters()):
        # Both streams reached every drone (a starved sender may replace one queued packet by the next).
        assert c.setpoints_sent - b.setpoints_sent + c.stream_superseded >= 150, c
        assert c.extpos_sent - b.extpos_sent + c.stream_superseded >= 150 and c.send_errors == 0, c
    link.land_all()


def test_a_host_that_stops_hearing_the_runtime_lands_its_drones(hosted):
    swarm, link, hosts = hosted(2, [[0, 1]], lost_runtime_timeout_s=0.5)
    link.takeoff(0.5, 1.0)
    time.sleep(1.2)
    goals = swarm.config.start_positions_m().copy()
    goals[:, 2] = 0.8
    stream_for(link, swarm, goals, 1.5, tick=True)  # the hold re-sends a tick message's setpoints
    assert (swarm.states().pos_m[:, 2] > 0.7).all()
    link._stop.set()            # the runtime freezes: no heartbeat, no setpoints
    link._watchdog.join(2.0)
    silent_from = time.monotonic()
    while hosts[0].lost_runtime_events == 0 and time.monotonic() - silent_from < 5.0:
        time.sleep(0.02)
    assert hosts[0].lost_runtime_events == 1
    assert hosts[0].held_setpoints >= 3     # it held their last goals until it decided to land them
    # 0.5 s after the last message it heard, which left up to one 0.1 s heartbeat before silent_from
    assert 0.35 <= time.monotonic() - silent_from < 2.0
    deadline = time.monotonic() + 6.0
    while not swarm.states().on_ground.all() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert swarm.states().on_ground.all() and not swarm.states().crashed.any()
    deadline = time.monotonic() + 10.0
    while hosts[0].core.assigned and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not hosts[0].core.assigned      # landed, closed: free for the next runtime


def test_the_runtime_treats_a_lost_host_like_losing_its_drones(hosted):
    lost = []
    swarm, link, hosts = hosted(4, [[0, 1], [2, 3]], on_link_lost="land_all")
    link._on_link_lost = lost.append
    link.takeoff(0.5, 1.0)
    time.sleep(1.2)
    hosts[1].abandon()          # host h1 crashes: its drones' links are gone with it
    deadline = time.monotonic() + 8.0
    while len(lost) < 2 and time.monotonic() < deadline:
        time.sleep(0.02)
    assert sorted(e.index for e in lost) == [2, 3] and "link host 'h1' silent" in lost[0].reason
    assert [d.phase for d in link.drones][2:] == ["lost", "lost"]
    deadline = time.monotonic() + 6.0
    while not swarm.states().on_ground[:2].all() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert swarm.states().on_ground[:2].all()   # on_link_lost = "land_all": the others land
    hosts[1].link.close()


def test_a_link_host_process_joins_over_tcp_and_flies_its_drones(make_swarm):
    swarm = make_swarm(2)
    endpoint = wire.free_loopback_endpoint()
    link = open_swarm_link(swarm.uris, remote_config(endpoint, [[0, 1]]))
    assert isinstance(link, HostedSwarmLink)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "host"), str(ROOT / "sim")]))
    process = subprocess.Popen([sys.executable, "-m", "swarmtouch", "link-host", "--connect", endpoint,
                                "--name", "h0"], env=env, stdout=subprocess.PIPE, text=True)
    try:
        assert "waiting for the runtime" in process.stdout.readline()
        link.connect()
        link.takeoff(0.5, 1.0)
        goals = swarm.config.start_positions_m().copy()
        goals[:, 2] = 0.6
        stream_for(link, swarm, goals, 1.5)
        assert swarm.states().pos_m[:, 2] == pytest.approx(0.6, abs=0.1)
        link.close()            # lands, closes; the host waits for the next runtime
        assert swarm.states().on_ground.all()
        assert process.poll() is None
    finally:
        link.close()
        process.terminate()
        process.wait(timeout=20)


def test_link_host_refuses_a_bad_endpoint_with_one_line():
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "host"), str(ROOT / "sim")]))
    done = subprocess.run([sys.executable, "-m", "swarmtouch", "link-host", "--connect", "192.168.1.10",
                           "--name", "radio1"], env=env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip().count("\n") == 0 and "tcp/192.168.1.10:7447" in done.stderr


def test_the_demo_flies_to_completion_with_its_links_in_two_link_host_processes(tmp_path):
    from swarmtouch.runlog import load_run
    from swarmtouch_sim.demo import run_demo

    from tests.runtime.runtime_testkit import QUICK_FLIGHT, QUICK_LINK

    # This test is about a whole flight through two host processes, not about how fast a loss is
    # seen (the tests above and the fault matrix judge the 0.5 s defaults): under make test's four
    # workers on 2 cores a process here stalled for 0.53 s once (clean-clone CI, 15:04 UTC), so the
    # loss timeouts get 1 s of slack.
    slack = {"lost_link_timeout_s": 1.0, "lost_runtime_timeout_s": 1.0, "lost_host_timeout_s": 1.0}
    result, _ = run_demo(guidance_s=3.0, glove=False, run_root=tmp_path, console=None,
                         flight=QUICK_FLIGHT, swarm_link={"hosts": 2, **QUICK_LINK, **slack})
    assert result.summary["completed"], result.summary["faults"]
    run = load_run(result.run_dir)
    guidance = run.column("phase") == "guidance"
    # 3 s at 80 Hz is 240 ticks; a starved loop skips some (171 seen at load 14 on 2 cores)
    assert guidance.sum() >= 120
    assert np.isfinite(run.column("latency_ms")[guidance]).mean() > 0.9


def test_a_host_the_runtime_started_exits_when_the_runtime_dies_before_assigning_it():
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "host"), str(ROOT / "sim")]))
    # A stand-in runtime: starts a --once host, waits until it runs, then dies.
    launcher = subprocess.Popen([sys.executable, "-c", (
        "import subprocess, sys\n"
        "p = subprocess.Popen([sys.executable, '-m', 'swarmtouch.commands.link_host', '--connect', "
        f"'{wire.free_loopback_endpoint()}', '--name', 'orphan', '--once'], stdout=subprocess.PIPE, text=True)\n"
        "print(p.pid, flush=True)\n"
        "p.stdout.readline()\n")], env=env, stdout=subprocess.PIPE, text=True)
    host_pid = int(launcher.stdout.readline())
    try:
        launcher.wait(timeout=60)

        def alive() -> bool:
            try:
                return Path(f"/proc/{host_pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
            except OSError:
                return False

        deadline = time.monotonic() + 20.0
        while alive() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not alive()
    finally:
        try:
            os.kill(host_pid, 9)
        except OSError:
            pass


def test_a_host_connecting_for_longer_than_the_timeout_keeps_hearing_the_runtime(make_swarm):
    from swarmtouch.links.crazyflie import CrazyflieSwarmLink

    class SlowToConnect(CrazyflieSwarmLink):
        def connect(self):
            time.sleep(1.5)     # 3 x the timeout: a dozen drones on a loaded machine
            return super().connect()

    swarm = make_swarm(2)
    endpoint = wire.free_loopback_endpoint()
    link = HostedSwarmLink(swarm.uris, remote_config(endpoint, [[0, 1]], lost_runtime_timeout_s=0.5))
    host = LinkHost("h0", [endpoint], link_factory=SlowToConnect).start()
    try:
        assert link.connect().connected == (0, 1)
        time.sleep(0.3)
        assert host.lost_runtime_events == 0 and host.link is not None
    finally:
        link.close()
        host.stop()
