"""``swarmtouch formation``: check a formation (built-in or from a config) before flying it."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from typing import TYPE_CHECKING

from swarmtouch.controller.builtin_spec import BUILTIN_ARGS, BUILTIN_SPEC_HELP, builtin_table
from swarmtouch.paramsets import ConfigError

if TYPE_CHECKING:
    from swarmtouch.controller.formation import Formation
    from swarmtouch.controller.formation_controller import ControllerParams

SPEC_HELP = (f"a built-in ({BUILTIN_SPEC_HELP}) or a TOML config with a [formation] "
             "table (and optionally [controller])")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "formation", help="check a formation and show its geometry, links and impedance response",
        description="Validate a formation (and the controller settings of a config) and show drones, "
                    "parents, nominal positions relative to the hand, and the stretch at a few hand speeds.")
    parser.add_argument("spec", metavar="SPEC", help=SPEC_HELP)
    parser.set_defaults(func=run)


def resolve(spec: str) -> tuple[Formation, ControllerParams]:
    """Formation and controller parameters named by ``spec`` (see :data:`SPEC_HELP`)."""
    # The controller (numpy, scipy) is imported here, not when the CLI starts: every
    # `swarmtouch` process registers this command, and the imports cost ~1 s of each start.
    from swarmtouch.controller.formation_config import formation_from_mapping
    from swarmtouch.controller.formation_controller import ControllerParams, load_controller_config

    if spec.partition(":")[0] in BUILTIN_ARGS and not Path(spec).suffix:
        table = builtin_table(spec)
        try:
            return formation_from_mapping(table, ""), ControllerParams()
        except ConfigError as exc:
            raise ConfigError(f"{spec}: {exc}") from None
    if not Path(spec).exists():
        raise ConfigError(f"{spec}: neither a built-in formation ({', '.join(BUILTIN_ARGS)}) nor an existing file")
    return load_controller_config(spec)


def describe(formation: Formation, params: ControllerParams) -> list[str]:
    """Human-readable lines about a formation and how it will respond."""
    from swarmtouch.controller.classifier import FormationClassifier

    classifier = FormationClassifier(formation, params.classifier, params.tick_s)
    lines = [f"formation {formation.name!r}: {formation.n_drones} drones, {formation.n_links} impedance links, "
             f"chain depth {int(formation.depth.max())}"]
    lines.append(f"  {'drone':<8} {'depth':>5}  {'nominal from hand [m]':<24} parents (offset [m])")
    for row, drone in enumerate(formation.drones):
        x, y, z = formation.nominal_m[row]
        parents = ", ".join(f"{link.parent} ({link.offset_m[0]:+.3f}, {link.offset_m[1]:+.3f}, {link.offset_m[2]:+.3f})"
                            for link in formation.links if link.child == drone)
        lines.append(f"  {drone:<8} {int(formation.depth[row]):>5}  ({x:+.3f}, {y:+.3f}, {z:+.3f})     {parents}")
    for imp in dict.fromkeys(link.impedance for link in formation.links):
        users = sum(link.impedance == imp for link in formation.links)
        stretch = ", ".join(f"{v} m/s: {min(abs(imp.steady_state_m(v)), imp.limit_m):.3f} m" for v in (0.5, 1.0, 1.5))
        lines.append(f"  impedance on {users} link(s): M={imp.mass_kg} kg, D={imp.damping_n_s_per_m} N s/m, "
                     f"K={imp.stiffness_n_per_m} N/m, Kv={imp.velocity_gain_n_s_per_m} N s/m, damping ratio "
                     f"{imp.damping_ratio:.3f}, limit {imp.limit_m} m ({imp.limit_mode})")
        lines.append(f"    steady lag per link at hand speed {stretch}")
    lines.append(f"  classifier: {params.classifier.metric}, nominal {classifier.nominal_m:.3f} m; extended above "
                 f"+{params.classifier.extended_above_pct:g} %, contracted below -{params.classifier.contracted_below_pct:g} %")
    return lines


def run(args: argparse.Namespace) -> int:
    try:
        formation, params = resolve(args.spec)
        print("\n".join(describe(formation, params)))
    except ConfigError as exc:
        print(f"swarmtouch formation: {exc}", file=sys.stderr)
        return 1
    return 0
