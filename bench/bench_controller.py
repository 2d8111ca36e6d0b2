"""Cost of one controller tick, and of the authors' approach (odeint per link and axis), in one run.

A tick is everything :meth:`FormationController.step` does: hand-velocity estimate, impedance
links, goals, safety and the formation classifier. The hand replays the fastest recorded operator
(60 Hz Vicon) read by an 80 Hz loop; drones track their goals perfectly. Formations: the paper's
rhombus for 4 drones, grids for more. The baseline integrates every link and axis with
``scipy.integrate.odeint`` over one tick, as the authors' code does. The machine is shared, so
compare the ratios, which are measured in the same run.

Also printed: the per-component cost for 4 and 1000 drones, the agreement between the exact
discretisation and odeint, the measured delay of the hand-velocity estimate, and the cost the
obstacles add (4 drones, a shared flight's 26 obstacles, its own hand; drones lag their goals
by 0.18 s so they meet the obstacles): a field the formation never touches (the vectorised clear
test only) and the flight through the field (goals walked round the posts).

Run: ``.venv/bin/python bench/bench_controller.py`` (about a minute; ``--quick`` for fewer
ticks).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from scipy.integrate import odeint

sys.path[:0] = [str(Path(__file__).resolve().parents[1] / "host"), str(Path(__file__).resolve().parents[1] / "sim")]

from swarmtouch.controller.formation_controller import ControllerParams, FormationController  # noqa: E402
from swarmtouch.controller.formation import Formation, grid, rhombus  # noqa: E402
from swarmtouch.controller.hand_velocity import HandPose, HandVelocityEstimator, HandVelocityParams  # noqa: E402
from swarmtouch.controller.safety import SafetyParams  # noqa: E402
from swarmtouch.obstacle_field import read_obstacles_csv  # noqa: E402
from swarmtouch_sim.data import flight_obstacle_paths, hand_trajectory_paths  # noqa: E402

TICK_S = 1.0 / 80.0
GRIDS = {16: (4, 4), 50: (5, 10), 200: (10, 20), 1000: (25, 40), 10000: (100, 100)}
TARGETS_US = {4: 50.0, 1000: 1000.0}


def formation_for(n: int) -> Formation:
    return rhombus() if n == 4 else grid(*GRIDS[n])


def params_for(formation: Formation) -> ControllerParams:
    # A room large enough for the largest grid, so the fence never clamps (the common case).
    reach = float(np.abs(formation.nominal_m).max()) + 5.0
    return ControllerParams(safety=SafetyParams(geofence_min_m=(-reach, -reach, -reach),
                                                geofence_max_m=(reach, reach, reach)))


def load_hand():
    path = [p for p in hand_trajectory_paths() if p.name.startswith("tamash")][0]
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    return data[:, 0], data[:, 1:4]


def hand_frames(stamps, pos, n_ticks):
    """The frame an 80 Hz loop sees at each tick (repeats included). The recording plays forwards
    and backwards in turn, so a long run has no jump."""
    duration = stamps[-1]
    frames = []
    for k in range(n_ticks):
        t = k * TICK_S
        lap, within = divmod(t, duration)
        if int(lap) % 2:
            within = duration - within
        i = int(np.searchsorted(stamps, within, side="right")) - 1
        stamp = stamps[i] if int(lap) % 2 == 0 else duration - stamps[i]
        frames.append(HandPose(pos[i], stamp_s=float(lap * duration + stamp)))
    return frames


def time_controller(n: int, n_ticks: int, stamps, pos) -> tuple[FormationController, list[float]]:
    formation = formation_for(n)
    controller = FormationController(formation, params_for(formation))
    frames = hand_frames(stamps, pos, n_ticks + 40)
    drones = pos[0] + formation.nominal_m
    clock = time.perf_counter_ns
    costs = []
    for k, frame in enumerate(frames):
        start = clock()
        tick = controller.step(k * TICK_S, frame, drones)
        costs.append((clock() - start) / 1e3)
        drones = tick.goals_m
    return controller, costs[40:]


def time_impedance(controller: FormationController, repeats: int) -> float:
    bank = controller.bank
    force = bank.force_n(np.array([0.3, -0.2, 0.05]))
    start = time.perf_counter_ns()
    for _ in range(repeats):
        bank.step(force)
    return (time.perf_counter_ns() - start) / 1e3 / repeats


def mass_spring_damper(state, _t, force, m, d, k):
    x, v = state
    return [v, (force - d * v - k * x) / m]


def time_odeint(controller: FormationController, n_ticks: int) -> tuple[float, float]:
    """Per-tick cost of odeint per link and axis, and its largest difference from the exact bank."""
    links = controller.formation.links
    p = links[0].impedance
    args = (p.mass_kg, p.damping_n_s_per_m, p.stiffness_n_per_m)
    hand_vel = np.array([0.3, -0.2, 0.05])
    state = np.zeros((len(links), 3, 2))
    bank = controller.bank
    bank.reset()
    span = [0.0, TICK_S]
    start = time.perf_counter_ns()
    for _ in range(n_ticks):
        for i, link in enumerate(links):
            for axis in range(3):
                force = link.impedance.velocity_gain_n_s_per_m * hand_vel[axis]
                state[i, axis] = odeint(mass_spring_damper, state[i, axis], span, args=(force, *args))[1]
    per_tick = (time.perf_counter_ns() - start) / 1e3 / n_ticks
    for _ in range(n_ticks):
        bank.step(bank.force_n(hand_vel))
    return per_tick, float(np.abs(bank.pos_m - state[..., 0]).max())


def component_costs(n: int, stamps, pos, repeats: int) -> dict[str, float]:
    """Cost of each stage of a tick, timed alone on realistic inputs [us]."""
    formation = formation_for(n)
    controller = FormationController(formation, params_for(formation))
    frames = hand_frames(stamps, pos, 200)
    drones = pos[0] + formation.nominal_m
    for k, frame in enumerate(frames[:100]):
        tick = controller.step(k * TICK_S, frame, drones)
        drones = tick.goals_m
    hand_pos, x_imp = tick.hand.predicted_pos_m, controller.bank.pos_m
    force = controller.bank.force_n(tick.hand.vel_mps)
    raw = controller.composer.compose(drones, hand_pos, x_imp)
    estimator = HandVelocityEstimator(controller.params.hand)
    stages = {
        "hand velocity": lambda k: estimator.update(k * TICK_S, frames[k % 200]),
        "impedance": lambda k: controller.bank.step(force),
        "goals": lambda k: controller.composer.compose(drones, hand_pos, x_imp),
        "safety": lambda k: controller._guard.apply(raw),
        "classifier": lambda k: controller.classifier.update(10.0 + k * TICK_S, drones, hand_pos),
    }
    costs = {}
    for name, stage in stages.items():
        start = time.perf_counter_ns()
        for k in range(repeats):
            stage(k)
        costs[name] = (time.perf_counter_ns() - start) / 1e3 / repeats
    return costs


def obstacle_costs(rounds: int) -> dict[str, tuple[float, float]]:
    """Median tick cost [us] (and its p99) of 4 drones without obstacles, with 26 far away, and
    flying through them, measured in interleaved rounds."""
    name = [n for n in flight_obstacle_paths() if n.startswith("evgeny-with")][0]
    field = read_obstacles_csv(flight_obstacle_paths()[name])
    far = [type(o)(o.name, o.radius_m, (o.center_m[0] + 50.0, o.center_m[1])) for o in field]
    path = [p for p in hand_trajectory_paths() if p.stem == name][0]
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    frames = hand_frames(data[:, 0], data[:, 1:4], int(data[-1, 0] / TICK_S))
    alpha = 1.0 - np.exp(-TICK_S / 0.18)
    costs: dict[str, list[float]] = {"none": [], "26 clear": [], "26 flown through": [], "ticks pushed": []}
    for _ in range(rounds):
        for label, obstacles in (("none", ()), ("26 clear", far), ("26 flown through", field)):
            controller = FormationController(rhombus(), ControllerParams(), obstacles=obstacles)
            drones = data[0, 1:4] + controller.formation.nominal_m
            clock = time.perf_counter_ns
            for k, frame in enumerate(frames):
                start = clock()
                tick = controller.step(k * TICK_S, frame, drones)
                cost = (clock() - start) / 1e3
                if k >= 40:
                    costs[label].append(cost)
                    if label == "26 flown through" and tick.obstacles.obstacle.max() >= 0:
                        costs["ticks pushed"].append(cost)
                drones = drones + alpha * (tick.goals_m - drones)
    return {label: (statistics.median(v), float(np.percentile(v, 99))) for label, v in costs.items() if v}


def measured_velocity_delay_s(params: HandVelocityParams, rate_hz: float) -> float:
    """Lag of the velocity estimate behind the true velocity under constant acceleration."""
    rng = np.random.default_rng(0)
    stamps = np.arange(int(3.0 * rate_hz)) / rate_hz + rng.uniform(-0.0008, 0.0008, int(3.0 * rate_hz))
    stamps[0] = 0.0
    estimator = HandVelocityEstimator(params)
    lags = []
    for t in stamps:
        moving = max(t - 0.5, 0.0)
        out = estimator.update(t, HandPose((0.5 * moving ** 2, 0.0, 1.0), stamp_s=t))
        if t > 2.0:
            lags.append(moving - out.vel_mps[0])
    return statistics.fmean(lags)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer ticks (noisier figures)")
    args = parser.parse_args()
    scale = 0.25 if args.quick else 1.0
    stamps, pos = load_hand()
    started = time.perf_counter()
    print("SwarmTouch controller cost per tick (80 Hz loop, fastest recorded hand)")
    print(f"{'drones':>7} {'links':>6} {'tick med':>9} {'p90':>8} {'p99':>8} {'impedance':>10} "
          f"{'odeint':>12} {'odeint/tick':>12} {'odeint/imp':>11} {'max |dx|':>9}")
    print(f"{'':>7} {'':>6} {'[us]':>9} {'[us]':>8} {'[us]':>8} {'[us]':>10} {'[us/tick]':>12} {'[x]':>12} "
          f"{'[x]':>11} {'[m]':>9}")
    results = {}
    for n in (4, 16, 50, 200, 1000, 10000):
        n_ticks = max(20, int((4000 if n <= 200 else 800 if n <= 1000 else 150) * scale))
        controller, costs = time_controller(n, n_ticks, stamps, pos)
        median = statistics.median(costs)
        p90, p99 = (float(v) for v in np.percentile(costs, [90, 99]))
        impedance = time_impedance(controller, max(20, int((4000 if n <= 1000 else 200) * scale)))
        odeint_ticks = 20 if n <= 50 else 5 if n <= 200 else 1
        odeint_us, agreement = time_odeint(controller, odeint_ticks)
        results[n] = median
        print(f"{n:>7} {controller.formation.n_links:>6} {median:>9.1f} {p90:>8.0f} {p99:>8.0f} {impedance:>10.1f} "
              f"{odeint_us:>12.0f} {odeint_us / median:>12.1f} {odeint_us / impedance:>11.0f} {agreement:>9.1e}")
    print("(p90/p99 include the shared machine's hiccups and, for large swarms, the ticks that rebuild\n"
          " the neighbour list; odeint/tick compares a whole tick with odeint's impedance part alone)")
    print("\nTargets (medians, on this machine):")
    for n, target in TARGETS_US.items():
        verdict = "met" if results[n] <= target else "MISSED"
        print(f"  {n:>5} drones: {results[n]:8.1f} us per tick, target <= {target:.0f} us: {verdict}")
    for n in (4, 1000):
        costs = component_costs(n, stamps, pos, max(50, int((3000 if n == 4 else 300) * scale)))
        parts = ", ".join(f"{name} {us:.1f}" for name, us in costs.items())
        print(f"\nStages for {n} drones [us, each timed alone]: {parts}")
    default = HandVelocityParams()
    print(f"\nHand-velocity delay (constant acceleration, jittery stamps): nominal {default.delay_s * 1e3:.0f} ms; "
          f"measured {measured_velocity_delay_s(default, 60.0) * 1e3:.0f} ms at 60 Hz, "
          f"{measured_velocity_delay_s(default, 80.0) * 1e3:.0f} ms at 80 Hz, "
          f"{measured_velocity_delay_s(default, 120.0) * 1e3:.0f} ms at 120 Hz")
    obstacles = obstacle_costs(max(1, int(3 * scale)))
    base = obstacles["none"][0]
    print("\nObstacles (4 drones, rhombus; the evgeny-with-glove flight's hand and 26 obstacles):")
    for label, (median, p99) in obstacles.items():
        extra = "" if label == "none" else f"  (+{median - base:.1f} us, x{median / base:.2f})"
        print(f"  {label:>17}: tick median {median:7.1f} us, p99 {p99:7.0f} us{extra}")
    numpy_call = min(_numpy_call_us() for _ in range(5))
    print(f"Reference: one tiny numpy operation costs {numpy_call:.2f} us on this machine.")
    print(f"Bench time {time.perf_counter() - started:.0f} s.")
    return 0


def _numpy_call_us() -> float:
    a, b = np.zeros((4, 3)), np.ones((4, 3))
    start = time.perf_counter_ns()
    for _ in range(20000):
        np.add(a, b)
    return (time.perf_counter_ns() - start) / 1e3 / 20000


if __name__ == "__main__":
    sys.exit(main())
