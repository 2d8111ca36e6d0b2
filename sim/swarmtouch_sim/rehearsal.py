"""``swarmtouch run --config FILE --sim``: rehearse a lab's config with every part simulated.

The lab's config is read and checked whole, exactly as for a flight. Then a simulated world
(:mod:`swarmtouch_sim.world`, in its own process) is built for *that* config: one simulated
Crazyflie per enabled drone (behind loopback UDP ports; starting at the drone's
``initial_position_m``, or on the floor under the hand's start in formation), a fake Motive
streaming every rigid body the config names (drones from the simulator's truth, the hand under
``mocap.hand_body`` on ``--hand``), and the glove emulator behind the config's glove transport.
Only the addresses change -- the ``[mocap]`` source becomes the fake Motive's, each URI a
loopback port, the glove's port the emulator's -- and the real runtime flies the rest unchanged:
the same loop rate, flight, formation, controller, geofence, drone types and link settings.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path
from typing import Callable

import numpy as np

from swarmtouch.runtime.config import RuntimeConfig
from swarmtouch.runtime.runner import Phase, RunResult, Runtime

#: Guidance of a rehearsal whose config guides until Ctrl-C (``loop.guidance_s = 0``) [s].
DEFAULT_REHEARSAL_GUIDANCE_S = 20.0

#: The glove transports the world can emulate, by the config's ``glove.transport``.
WORLD_GLOVES = {"xbee": "xbee", "serial": "serial"}


def hand_start_m(config: RuntimeConfig) -> tuple[float, float, float]:
    """Where the rehearsal's hand starts: 0.6 m left of the geofence's centre, 1 m up (inside it);
    the sweep takes it 1.2 m to the right and back, as in the demo."""
    lo, hi = (np.asarray(v, float) for v in (config.controller.safety.geofence_min_m,
                                              config.controller.safety.geofence_max_m))
    centre = (lo + hi) / 2.0
    return float(centre[0]), float(centre[1]) + 0.6, float(np.clip(1.0, lo[2], hi[2]))


def world_layout(config: RuntimeConfig, *, charges: dict[str, float] | None = None,
                 starts: dict[str, tuple[float, float, float]] | None = None) -> dict:
    """The ``--layout`` of :mod:`swarmtouch_sim.world` for ``config``'s drones and hand.

    ``charges`` sets a drone's starting battery charge (0..1) by name; ``starts`` puts a drone
    somewhere else than its ``initial_position_m`` (a drone set down in the wrong place).
    """
    charges, starts = charges or {}, starts or {}
    where = {d.name: starts.get(d.name, d.initial_position_m) for d in config.drones}
    drones = [{"body": d.body, "start_m": list(where[d.name]) if where[d.name] is not None else None,
               "arming_required": config.drone_type(i).arming_required, "charge": charges.get(d.name)}
              for i, d in enumerate(config.drones)]
    return {"drones": drones, "hand_body": config.hand_body, "hand_start_m": list(hand_start_m(config)),
            "nominal_m": np.asarray(config.formation.nominal_m, float).tolist()}


def simulated_config(config: RuntimeConfig, info: dict, *, toc_cache_dir: Path, guidance_s: float | None,
                     log_dir: Path | None = None) -> RuntimeConfig:
    """``config`` with the world's addresses (``info``) in place of the lab's; nothing else changes."""
    from swarmtouch.links.glove.config import parse_glove_config
    from swarmtouch.mocap import parse_source_config

    drones = tuple(dataclasses.replace(d, uri=uri) for d, uri in zip(config.drones, info["uris"]))
    glove = config.glove
    if glove is not None:
        transport = parse_glove_config(info["glove"]).transport
        glove = dataclasses.replace(glove, link=dataclasses.replace(glove.link, transport=transport))
    loop = config.loop
    if guidance_s is not None or not loop.guidance_s:
        loop = dataclasses.replace(loop, guidance_s=float(guidance_s or DEFAULT_REHEARSAL_GUIDANCE_S))
    replaced = {"mocap": info["mocap"], "uris": info["uris"], "glove": info.get("glove"),
                "guidance_s": loop.guidance_s}
    text = (config.text + "\n# swarmtouch run --sim: these settings were replaced by the simulators':\n# "
            + json.dumps(replaced) + "\n")
    return dataclasses.replace(
        config, mocap=parse_source_config(dict(info["mocap"])), drones=drones, glove=glove, loop=loop, text=text,
        swarm_link=dataclasses.replace(config.swarm_link, toc_cache_dir=str(toc_cache_dir)),
        log_dir=log_dir if log_dir is not None else config.log_dir)


def fly_in_world(world, make_config: Callable[[dict, Path], RuntimeConfig], run_root: Path, out_dir: Path, *,
                 console: Callable[[str], None] | None = print, world_actions: Callable | None = None,
                 foxglove: tuple[str, int] | None = None, console_server=None, **runtime_options) -> RunResult:
    """Run the real runtime against a started world, then stop the world and keep its record.

    ``make_config(world.info, toc_cache_dir)`` gives the config that reaches the world. The
    world's own record (truth, glove motors) goes into the run directory as ``world_*``.
    """
    result: RunResult | None = None
    try:
        cache = run_root / ".toc-cache"  # the drones' TOCs are cached here (faster connects)
        cache.mkdir(mode=0o700, parents=True, exist_ok=True)  # the link refuses a group-writable one
        config = make_config(world.info, cache)
        runtime: Runtime | None = None

        def on_phase(phase: Phase) -> None:
            if phase == Phase.GUIDANCE:
                world.command("hand")
            if world_actions is not None:
                world_actions(runtime, world, phase)

        from swarmtouch.console import session

        runtime = Runtime(config, console=console, on_phase=on_phase, run_root=run_root, foxglove=foxglove,
                          publishers=session.publishers(console_server), **runtime_options)
        session.attach(console_server, runtime)
        result = runtime.run()
    finally:
        world.close()
        if out_dir.exists() and result is not None:
            for item in out_dir.iterdir():
                item.rename(result.run_dir / f"world_{item.name}")
        shutil.rmtree(out_dir, ignore_errors=True)
    return result


def rehearse(config: RuntimeConfig, *, hand: str = "sweep", peak_speed_mps: float = 1.5,
             guidance_s: float | None = None, run_root: Path | None = None,
             console: Callable[[str], None] | None = print, world_actions: Callable | None = None,
             charges: dict[str, float] | None = None, starts: dict | None = None,
             foxglove: tuple[str, int] | None = None,
             console_server=None, **runtime_options) -> RunResult:
    """Fly ``config`` (a lab's, validated) against a simulated world made for it.

    Parameters
    ----------
    config : RuntimeConfig
    hand : str
        ``sweep``, ``figure8``, ``hold``, or a recorded hand (CSV, flight folder, ROS bag).
    guidance_s : float, optional
        Guidance length [s]; by default the config's, or :data:`DEFAULT_REHEARSAL_GUIDANCE_S`
        when the config guides until Ctrl-C.
    run_root : Path, optional
        Where the run directory goes (the config's ``run.log_dir`` by default).
    charges : dict, optional
        Starting battery charge (0..1) per drone name.
    starts : dict, optional
        Where a drone really stands ``(x, y, z)`` by name, if not at its ``initial_position_m``.
    **runtime_options
        Passed to :class:`~swarmtouch.runtime.runner.Runtime` (``dry_run``...).

    Raises
    ------
    ValueError
        The config's glove transport has no emulator here.
    """
    from swarmtouch_sim.world_process import WorldProcess

    glove = "none"
    if config.glove is not None:
        kind = type(config.glove.link.transport).__name__
        glove = next((g for name, g in WORLD_GLOVES.items() if kind.lower().startswith(name)), None)
        if glove is None:
            raise ValueError(f"glove.transport: {kind} has no emulator for --sim; use xbee or serial to rehearse")
    run_root = Path(run_root if run_root is not None else config.log_dir)
    run_root.mkdir(parents=True, exist_ok=True)
    out_dir = run_root / ".world"
    layout_file = run_root / ".world-layout.json"
    layout_file.write_text(json.dumps(world_layout(config, charges=charges, starts=starts)))
    try:
        world = WorldProcess(out=out_dir, hand=hand, peak_speed=peak_speed_mps, glove=glove, layout=layout_file)
    except BaseException:
        shutil.rmtree(out_dir, ignore_errors=True)
        raise
    finally:
        layout_file.unlink(missing_ok=True)
    return fly_in_world(world, lambda info, cache: simulated_config(config, info, toc_cache_dir=cache,
                                                                    guidance_s=guidance_s, log_dir=run_root),
                        run_root, out_dir, console=console, world_actions=world_actions, foxglove=foxglove,
                        console_server=console_server, **runtime_options)
