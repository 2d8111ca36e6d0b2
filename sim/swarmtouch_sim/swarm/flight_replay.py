"""Replay a recorded real flight's setpoints into the simulated swarm and compare the paths.

A flight is the position setpoints sent to each drone and where the motion capture saw it
(the shared flights' folders: ``cfN_setpoint.csv``, ``cfN_vicon.csv``; or a ROS 1/2 bag with
``/vicon/cfN/cfN`` and ``/cfN_sp``). :func:`replay_flight` starts every simulated drone
hovering at its first recorded position, then sends the raw CRTP position setpoints
(generic commander type 7) at the recorded times, in lockstep, and samples the simulated
paths at the recorded motion-capture times. :func:`fit_lag_model` fits the two-parameter
reference (dead time + first-order lag) the simulator is judged against.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.signal import lfilter

from swarmtouch_sim.swarm import crtp
from swarmtouch_sim.swarm.config import (AirframeParams, CommanderTiming, ControllerParams,
                                         EstimatorParams, SwarmConfig)
from swarmtouch_sim.swarm.firmware import DroneFirmware
from swarmtouch_sim.swarm.model import SwarmModel

#: Simulated seconds of hover at the first recorded position before the setpoints start:
#: long enough for the thrust integrators to settle.
PREROLL_S = 3.0


def crazyflie_ros_vicon_config(n_drones: int, start_m: tuple[tuple[float, float, float], ...]) -> SwarmConfig:
    """The simulated Crazyflie as the shared real flights flew it (crazyflie_ros, Vicon extpos).

    Every value is physical and shared by all drones and flights (the README's calibration
    table lists the sources):

    - controller: the firmware's Mellinger (``stabilizer.controller = 2``) with its default
      gains; with the same latencies the PID cascade's xy RMS is 1.03-1.67x the fitted lag
      model's on these flights (1.44-1.67x on the fast one), Mellinger's 0.32-0.65x;
    - mass 0.032 kg: a Crazyflie 2.0 with Vicon markers, the mass Mellinger assumes (with
      0.027 kg the replays are 1.3-3.3 cm off in z, with 0.032 kg 0.4-1.2 cm);
    - tracking at 60 Hz (the bag's Vicon rate), 30 ms old (the simulator's default, measured
      on the bag, see :class:`~swarmtouch_sim.swarm.config.EstimatorParams`);
    - setpoint latency 10 ms: a Crazyradio's order of magnitude; the flights bound it below
      about 30 ms (see :class:`~swarmtouch_sim.swarm.config.CommanderTiming`).
    """
    return SwarmConfig(
        n_drones=n_drones, base_port=0, initial_positions_m=start_m,
        airframe=AirframeParams(mass_kg=0.032),
        controller=ControllerParams(kind="mellinger"),
        estimator=EstimatorParams(measurement_rate_hz=60.0),
        commander=CommanderTiming(setpoint_latency_s=0.01),
    )


@dataclass(frozen=True)
class Track:
    """Timed positions: ``t_s (N,)`` and ``pos_m (N, 3)``."""

    t_s: np.ndarray
    pos_m: np.ndarray


@dataclass(frozen=True)
class Flight:
    """Setpoints and measured positions of each drone, on one clock (s from the first message)."""

    name: str
    setpoints: dict[str, Track]
    measured: dict[str, Track]

    @property
    def drones(self) -> list[str]:
        """Drones with both setpoints and measurements, sorted."""
        return sorted(set(self.setpoints) & set(self.measured))


def _csv(path: Path) -> np.ndarray:
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: cannot read it as a flight CSV ({exc})") from None
    if data.shape[0] < 2 or data.shape[1] < 4:
        raise ValueError(f"{path}: needs a header and at least two rows t_s,x_m,y_m,z_m")
    return data


def load_flight(path: str | Path) -> Flight:
    """Load a flight folder (``cfN_setpoint.csv`` + ``cfN_vicon.csv``) or a ROS bag.

    Raises
    ------
    ValueError
        Nothing to replay there; the message says what was expected.
    """
    path = Path(path)
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        sps = {p.name.split("_")[0]: _csv(p) for p in sorted(path.glob("cf*_setpoint.csv"))}
        meas = {p.name.split("_")[0]: _csv(p) for p in sorted(path.glob("cf*_vicon.csv"))}
        if not set(sps) & set(meas):
            raise ValueError(f"{path}: no cfN_setpoint.csv with a matching cfN_vicon.csv; "
                             "give a flight folder or a bag")
        return Flight(path.name, {k: Track(v[:, 0], v[:, 1:4]) for k, v in sps.items()},
                      {k: Track(v[:, 0], v[:, 1:4]) for k, v in meas.items()})
    return _load_bag_flight(path)


def _load_bag_flight(path: Path) -> Flight:
    from swarmtouch.mocap.recording import RecordingError
    from swarmtouch.mocap.rosbag_reader import bag_topics, read_bag_samples

    try:
        topics = bag_topics(path)
    except RecordingError as exc:
        raise ValueError(str(exc)) from None
    names = sorted(t[1:-3] for t in topics if t.startswith("/cf") and t.endswith("_sp"))
    names = [n for n in names if f"/vicon/{n}/{n}" in topics]
    if not names:
        raise ValueError(f"{path}: no /cfN_sp setpoint topic with a matching /vicon/cfN/cfN")
    wanted = {f"{n}_sp": f"/{n}_sp" for n in names} | {n: f"/vicon/{n}/{n}" for n in names}
    try:
        samples = read_bag_samples(path, wanted)
    except RecordingError as exc:
        raise ValueError(str(exc)) from None
    t0 = min(rows[0][0] for rows in samples.values())

    def track(rows: list) -> Track:
        return Track(np.array([r[0] for r in rows]) - t0, np.array([r[1] for r in rows]))

    return Flight(path.stem, {n: track(samples[f"{n}_sp"]) for n in names},
                  {n: track(samples[n]) for n in names})


@dataclass(frozen=True)
class ReplayResult:
    """Simulated and real positions of each drone at the real measurement times."""

    flight: Flight
    times_s: dict[str, np.ndarray]
    real_m: dict[str, np.ndarray]
    sim_m: dict[str, np.ndarray]

    def rms_m(self, drone: str) -> tuple[float, float, float, float, float]:
        """RMS error of x, y, z, the xy distance, and the 3-D distance [m]."""
        e = self.sim_m[drone] - self.real_m[drone]
        x, y, z = np.sqrt(np.mean(e ** 2, axis=0))
        return float(x), float(y), float(z), float(np.hypot(x, y)), float(np.sqrt(x * x + y * y + z * z))


def _position_packet(xyz: np.ndarray) -> bytes:
    return crtp.encode(crtp.PORT_GENERIC_SETPOINT, 0, struct.pack("<Bffff", 7, *map(float, xyz), 0.0))


def replay_flight(flight: Flight, drones: list[str] | None = None,
                  config: SwarmConfig | None = None) -> ReplayResult:
    """Fly the recorded setpoints in the simulator (lockstep) and sample its paths.

    Parameters
    ----------
    flight : Flight
    drones : list of str, optional
        Which drones (default every drone of the flight); they fly together.
    config : SwarmConfig, optional
        Default :func:`crazyflie_ros_vicon_config`; ``n_drones`` and start positions are set here.
    """
    names = drones or flight.drones
    missing = [d for d in names if d not in flight.drones]
    if missing:
        raise ValueError(f"no drone {', '.join(missing)} in {flight.name}; it has {', '.join(flight.drones)}")
    start = tuple(tuple(float(v) for v in flight.measured[d].pos_m[0]) for d in names)
    base = config or crazyflie_ros_vicon_config(len(names), start)
    model = SwarmModel(replace(base, n_drones=len(names), initial_positions_m=start, base_port=0))
    firmware = [DroneFirmware(i, model) for i in range(len(names))]
    hold = [_position_packet(np.array(p)) for p in start]
    t0_s = flight.measured[names[0]].t_s[0]
    steps_per_tick = int(round(model.dt_control_s / model.dt_s))
    for k in range(int(round(PREROLL_S / model.dt_s))):
        if k % steps_per_tick == 0:
            for fw, pk in zip(firmware, hold):
                fw.handle(pk)
        model.step()
    t_start = model.t_s - t0_s
    end_s = max(float(flight.measured[d].t_s[-1]) for d in names)
    cursor = [0] * len(names)
    times, trace = [], []
    while model.t_s - t_start <= end_s + model.dt_s:
        now = model.t_s - t_start
        for i, d in enumerate(names):
            sp = flight.setpoints[d]
            while cursor[i] < len(sp.t_s) and sp.t_s[cursor[i]] <= now:
                firmware[i].handle(_position_packet(sp.pos_m[cursor[i]]))
                cursor[i] += 1
        model.step()
        times.append(model.t_s - t_start)
        trace.append(model.body.pos_m.copy())
    t_sim, pos_sim = np.array(times), np.array(trace)
    out_t, real, sim = {}, {}, {}
    for i, d in enumerate(names):
        meas, sp = flight.measured[d], flight.setpoints[d]
        # Compared while setpoints are streaming: after the last one the real drone was handed
        # to other software (landing), which the recording does not show.
        keep = (meas.t_s >= sp.t_s[0]) & (meas.t_s <= sp.t_s[-1])
        out_t[d] = meas.t_s[keep]
        real[d] = meas.pos_m[keep]
        sim[d] = np.column_stack([np.interp(out_t[d], t_sim, pos_sim[:, i, j]) for j in range(3)])
    return ReplayResult(flight, out_t, real, sim)


def lag_model(sp: Track, t_s: np.ndarray, dead_time_s: float, lag_s: float, dt_s: float = 0.005) -> np.ndarray:
    """Positions at ``t_s`` of the reference model: the held setpoint, delayed and low-passed."""
    grid = np.arange(sp.t_s[0], t_s[-1] + dt_s, dt_s)
    idx = np.clip(np.searchsorted(sp.t_s, grid - dead_time_s, side="right") - 1, 0, None)
    u = sp.pos_m[idx]
    a = 1.0 - np.exp(-dt_s / lag_s)
    # y[k] = y[k-1] + a (u[k] - y[k-1]) from y[0] = u[0], as one IIR filter in C: the fit calls
    # this ~700 times per drone, and the Python loop took 48 s of the calibration tests' 50 s.
    y = lfilter([a], [1.0, a - 1.0], u, axis=0, zi=((1.0 - a) * u[:1]))[0]
    return np.column_stack([np.interp(t_s, grid, y[:, j]) for j in range(u.shape[1])])


def fit_lag_model(flight: Flight, drone: str) -> tuple[float, float, float]:
    """Best dead time and lag (grid 10 ms, then 2 ms) for one drone; returns (xy RMS, d, tau)."""
    sp, meas = flight.setpoints[drone], flight.measured[drone]
    keep = (meas.t_s >= sp.t_s[0]) & (meas.t_s <= sp.t_s[-1])
    t, real = meas.t_s[keep], meas.pos_m[keep, :2]
    xy = Track(sp.t_s, sp.pos_m[:, :2])

    def rms(d: float, tau: float) -> float:
        return float(np.sqrt(np.mean(np.sum((lag_model(xy, t, d, tau) - real) ** 2, axis=1))))

    best = min((rms(d, tau), d, tau) for d in np.arange(0.0, 0.5, 0.02) for tau in np.arange(0.02, 0.5, 0.02))
    _, d0, tau0 = best
    fine = min((rms(d, tau), d, tau) for d in np.arange(max(d0 - 0.02, 0.0), d0 + 0.021, 0.005)
               for tau in np.arange(max(tau0 - 0.02, 0.005), tau0 + 0.021, 0.005))
    return min(best, fine)
