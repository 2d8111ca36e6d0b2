"""``swarmtouch demo``: the whole system in simulation, through the real client libraries.

The simulated world (swarm behind UDP, fake Motive server, glove emulator behind an XBee
emulator) runs in a child process; this process runs the real runtime against it through cflib,
natnet and digi-xbee, exactly as it would fly a lab's hardware.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Callable

import tomli_w

from swarmtouch.runtime.config import load_runtime_config
from swarmtouch.runtime.runner import RunResult


def _present(values: dict) -> dict:
    """``values`` without the keys set to None (TOML has no null: an absent key keeps its default)."""
    return {key: value for key, value in values.items() if value is not None}


def demo_config_text(info: dict, *, guidance_s: float, name: str = "demo", flight: dict | None = None,
                     swarm_link: dict | None = None, glove: dict | None = None) -> str:
    """The runtime config (TOML) that reaches the simulated world described by ``info``;
    ``flight``, ``swarm_link`` and ``glove`` override keys of those tables."""
    from swarmtouch_sim.world import formation_table

    document = {
        "run": {"name": name},
        "loop": {"rate_hz": 80.0, "guidance_s": float(guidance_s)},
        "flight": {"takeoff_height_m": 0.5, "takeoff_s": 2.0, "approach_s": 2.5, **(flight or {})},
        "mocap": {**info["mocap"], "hand_body": "hand"},
        "drones": [{"name": drone, "uri": uri, "body": drone} for drone, uri in zip(info["drones"], info["uris"])],
        "formation": formation_table(info.get("formation", "rhombus")),
        "swarm_link": _present({"connect_timeout_s": 15.0, "toc_cache_dir": info.get("toc_cache_dir"),
                                **(swarm_link or {})}),
    }
    if info.get("glove"):
        document["glove"] = _present({**info["glove"], **(glove or {})})
    if info.get("obstacles"):
        # The simulated Crazyflie lags its setpoint by ~0.2 s and cuts inside an arc: at the
        # sweep's 1.5 m/s it came 10 cm inside a goal held 0.1 m off a 0.15 m post (measured).
        document["controller"] = {"obstacles": {"margin_m": 0.25}}
        # Tracked by the fake Motive, as a lab's obstacles would be: the controller reads every frame.
        document["obstacles"] = [_present({"name": o["name"], "body": o["name"], "radius_m": o["radius_m"],
                                           "height_m": o.get("height_m")}) for o in info["obstacles"]]
    return "# Written by `swarmtouch demo` for the simulated world it started.\n" + tomli_w.dumps(document)


def run_demo(*, guidance_s: float = 20.0, hand: str = "sweep", peak_speed_mps: float = 1.5, glove: bool = True,
             formation: str = "rhombus", obstacles: Path | None = None,
             run_root: Path = Path("runs"), console: Callable[[str], None] | None = print,
             world_actions: Callable | None = None, flight: dict | None = None,
             foxglove: tuple[str, int] | None = None, console_server=None, keys: bool = False,
             swarm_link: dict | None = None, glove_link: dict | None = None) -> tuple[RunResult, str]:
    """Start the simulated world, run the runtime against it, stop the world.

    Parameters
    ----------
    guidance_s : float
        Length of the guidance phase [s].
    hand : str
        ``"sweep"`` (the paper's right-to-left sweep, back and forth), ``figure8``, ``hold``, or
        the path of a recorded hand CSV.
    peak_speed_mps : float
        Peak speed of synthetic hands [m/s].
    glove : bool
        Run the glove emulator behind the XBee emulator.
    formation : str
        ``rhombus`` (the paper's four drones), ``triangle``, ``line:N`` or ``grid:RxC``.
    obstacles : Path, optional
        Obstacle CSV: the world streams them as rigid bodies and flags collisions, the runtime
        flies round them.
    run_root : Path
        Where the run directory goes.
    console : callable, optional
        Progress lines.
    world_actions : callable, optional
        ``world_actions(runtime, world, phase)`` on every phase change (fault tests use it).
    foxglove : (host, port), optional
        Serve the flight live to Foxglove (``swarmtouch demo --foxglove``).
    flight : dict, optional
        Overrides of the config's ``[flight]`` table (e.g. a shorter ``takeoff_s`` for tests).
    swarm_link : dict, optional
        Overrides of its ``[swarm_link]`` table (e.g. ``{"hosts": 4}``: the links in link hosts).
    glove_link : dict, optional
        Overrides of its ``[glove]`` table (e.g. a shorter ``supply_check_period_ms`` for tests).
    console_server : swarmtouch.console.server.ConsoleServer, optional
        A running operator console to feed and take commands from.
    keys : bool
        Read single keys from the terminal (:mod:`swarmtouch.runtime.keys`).

    Returns
    -------
    (RunResult, str)
        The run, and the world's stderr.

    A start that fails before the runtime runs (the world does not start, the config it
    writes is refused) raises and leaves no run directory and no ``.world/`` behind; once the
    runtime runs, its run directory holds the world's record too, and ``summary.json`` says
    how the run ended (``completed``, ``ended_by``, ``exit_code``).
    """
    from swarmtouch_sim.rehearsal import fly_in_world
    from swarmtouch_sim.world_process import WorldProcess

    out_dir = run_root / ".world"
    try:
        world = WorldProcess(out=out_dir, hand=hand, peak_speed=peak_speed_mps, glove="xbee" if glove else "none",
                             formation=formation, **({"obstacles": obstacles} if obstacles else {}))
    except BaseException:
        shutil.rmtree(out_dir, ignore_errors=True)  # what a world that died starting wrote
        raise

    def make_config(info: dict, cache: Path):
        text = demo_config_text({**info, "toc_cache_dir": str(cache)}, guidance_s=guidance_s, flight=flight,
                                swarm_link=swarm_link, glove=glove_link)
        return load_runtime_config(__import__("tomllib").loads(text), text=text)

    result = fly_in_world(world, make_config, run_root, out_dir, console=console, world_actions=world_actions,
                          foxglove=foxglove, console_server=console_server, keys=keys)
    return result, world.close()  # closed already: this is its stderr
