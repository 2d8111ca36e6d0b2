"""Formation graphs: built-ins, any graph from TOML, and the validation of broken ones."""

from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest

from swarmtouch.controller.formation import (
    HAND,
    Formation,
    Link,
    grid,
    line,
    rhombus,
    triangle,
)
from swarmtouch.controller.formation_config import formation_from_mapping, load_formation
from swarmtouch.controller.impedance import ImpedanceParams
from swarmtouch.paramsets import ConfigError


def link_lengths(formation):
    nominal = np.vstack([formation.nominal_m, np.zeros(3)])
    return np.linalg.norm(nominal[formation.child_index] - nominal[formation.parent_index], axis=1)


def test_rhombus_is_the_papers_four_drone_formation():
    f = rhombus()
    assert f.drones == ("cf1", "cf2", "cf3", "cf4")
    assert f.parents_of("cf1") == (HAND,)
    assert f.parents_of("cf2") == f.parents_of("cf3") == ("cf1",)
    assert f.parents_of("cf4") == ("cf2", "cf3")
    np.testing.assert_allclose(link_lengths(f), 0.5)
    assert np.linalg.norm(f.nominal_m[3] - f.nominal_m[0]) == pytest.approx(0.5 * math.sqrt(2.0))
    assert f.depth.tolist() == [1, 2, 2, 3]


def test_triangle_is_the_journal_versions_three_drones_with_every_side_a_link():
    f = triangle()
    assert f.n_drones == 3 and f.n_links == 4
    np.testing.assert_allclose(link_lengths(f), 0.4)
    assert f.parents_of("cf3") == ("cf1", "cf2")


def test_line_chains_each_drone_behind_the_previous():
    f = line(5, spacing_m=0.3)
    assert f.depth.tolist() == [1, 2, 3, 4, 5]
    np.testing.assert_allclose(f.nominal_m[:, 0], [-0.3, -0.6, -0.9, -1.2, -1.5])


def test_grid_has_neighbours_one_spacing_apart_and_is_centred_on_the_hand():
    f = grid(3, 4, spacing_m=0.5)
    assert f.n_drones == 12
    drone_links = f.parent_index < f.n_drones
    np.testing.assert_allclose(link_lengths(f)[drone_links], 0.5)
    assert f.nominal_m[:, 1].mean() == pytest.approx(0.0)
    assert sorted(set(np.round(f.nominal_m[:, 0], 9))) == [-1.5, -1.0, -0.5]
    assert sum(len(f.parents_of(d)) == 2 for d in f.drones) == 6, "rows 2-3 off the middle column"
    assert f.parents_of(f.drones[1]) == (HAND,), "the middle of the first row follows the hand"


def test_nominal_positions_average_a_drones_parents():
    f = Formation("bent", ("a", "b", "c"), (
        Link("a", HAND, (-1.0, 0.0, 0.0)),
        Link("b", HAND, (-1.0, 1.0, 0.0)),
        Link("c", "a", (-1.0, 0.0, 0.0)),
        Link("c", "b", (-1.0, -0.8, 0.0)),
    ))
    np.testing.assert_allclose(f.nominal_m[2], [-2.0, 0.1, 0.0])


@pytest.mark.parametrize("drones, links, message", [
    ((), (), "has no drones"),
    (("a", "a"), (Link("a", HAND, (1, 0, 0)),), "'a' is listed twice"),
    (("hand",), (), "is the operator's hand"),
    (("a",), (Link("a", "ghost", (1, 0, 0)),), "unknown parent 'ghost'; use 'hand' or one of the drones: a"),
    (("a",), (Link("b", HAND, (1, 0, 0)),), "unknown child 'b'"),
    (("a",), (Link("a", "a", (1, 0, 0)),), "cannot follow itself"),
    (("a", "b"), (Link("a", HAND, (1, 0, 0)),), r"drone\(s\) b have no link"),
    (("a",), (Link("a", HAND, (1, 0, 0)), Link("a", HAND, (2, 0, 0))), "duplicate link"),
    (("a", "b", "c"), (Link("a", HAND, (1, 0, 0)), Link("b", "c", (1, 0, 0)), Link("c", "b", (1, 0, 0))),
     "cycle (b -> c -> b|c -> b -> c)"),
])
def test_broken_graphs_are_rejected_with_the_fix(drones, links, message):
    with pytest.raises(ValueError, match=message):
        Formation("broken", drones, links)


def test_a_longer_cycle_is_named_in_full():
    links = (Link("a", HAND, (1, 0, 0)), Link("b", "d", (1, 0, 0)), Link("c", "b", (1, 0, 0)),
             Link("d", "c", (1, 0, 0)), Link("b", "a", (1, 0, 0)))
    with pytest.raises(ValueError, match="cycle") as err:
        Formation("loop", ("a", "b", "c", "d"), links)
    loop = str(err.value).split("cycle ")[1].split(";")[0].split(" -> ")
    assert sorted(loop[:-1]) == ["b", "c", "d"] and loop[0] == loop[-1]


@pytest.mark.parametrize("offset, message", [((1.0, 0.0), "must have 3 numbers"), ((1.0, math.nan, 0.0), "finite")])
def test_a_link_needs_a_finite_3d_offset(offset, message):
    with pytest.raises(ValueError, match=message):
        Link("a", HAND, offset)


@pytest.mark.parametrize("factory, kwargs, message", [
    (line, dict(n=0), "n: must be a whole number >= 1"),
    (grid, dict(rows=2, cols=0), "cols: must be a whole number >= 1"),
    (rhombus, dict(side_m=-0.5), "side_m: must be a positive length"),
    (triangle, dict(hand_distance_m=0.0), "hand_distance_m: must be a positive length"),
])
def test_builtins_reject_bad_sizes(factory, kwargs, message):
    with pytest.raises(ValueError, match=message):
        factory(**kwargs)


def write(tmp_path, text):
    path = tmp_path / "formation.toml"
    path.write_text(textwrap.dedent(text))
    return path


def test_a_builtin_loads_from_toml_with_shared_impedance(tmp_path):
    path = write(tmp_path, """
        [formation]
        builtin = "grid"
        rows = 2
        cols = 3
        spacing_m = 0.4
        [formation.impedance]
        limit_m = 0.2
        velocity_gain_n_s_per_m = -5.0
    """)
    f = load_formation(path)
    expected = grid(2, 3, 0.4, ImpedanceParams(limit_m=0.2, velocity_gain_n_s_per_m=-5.0))
    assert f == expected


def test_an_explicit_graph_loads_from_toml_with_per_link_overrides(tmp_path):
    path = write(tmp_path, """
        [formation]
        name = "pair"
        drones = ["lead", "wing"]
        [formation.impedance]
        stiffness_n_per_m = 30.0
        [[formation.links]]
        child = "lead"
        parent = "hand"
        offset_m = [-0.5, 0.0, 0.0]
        [[formation.links]]
        child = "wing"
        parent = "lead"
        offset_m = [-0.4, 0.3, 0]
        impedance = { limit_m = 0.1 }
    """)
    f = load_formation(path)
    assert f.name == "pair" and f.drones == ("lead", "wing")
    assert f.links[0].impedance == ImpedanceParams(stiffness_n_per_m=30.0)
    assert f.links[1].impedance == ImpedanceParams(stiffness_n_per_m=30.0, limit_m=0.1)
    np.testing.assert_allclose(f.nominal_m[1], [-0.9, 0.3, 0.0])


GOOD_LINKS = [{"child": "a", "parent": "hand", "offset_m": [-0.5, 0, 0]}]


@pytest.mark.parametrize("table, message", [
    ({"drones": ["a"]}, r"formation\.links: missing"),
    ({"drones": ["a"], "links": GOOD_LINKS, "colour": "red"}, r"formation\.colour: unknown key"),
    ({"drones": ["a"], "links": [{"child": "a", "parent": "hand"}]}, r"formation\.links\[0\]\.offset_m: missing; give \[dx, dy, dz\]"),
    ({"drones": ["a"], "links": [{"child": "a", "parent": "b", "offset_m": [0, 0, 0]}]},
     r"formation\.links\[0\]\.parent: unknown parent 'b'; use 'hand' or one of: a"),
    ({"drones": ["a"], "links": [{"child": "z", "parent": "hand", "offset_m": [0, 0, 0]}]},
     r"formation\.links\[0\]\.child: unknown drone 'z'"),
    ({"drones": ["a"], "links": [{"child": "a", "parent": "hand", "offset_m": [0, 0]}]},
     r"formation\.links\[0\]\.offset_m: must have 3 numbers"),
    ({"drones": ["a"], "links": [{"child": "a", "parent": "hand", "offset": [0, 0, 0]}]},
     r"formation\.links\[0\]\.offset: unknown key; did you mean 'offset_m'\?"),
    ({"drones": ["a"], "links": [{"child": "a", "parent": "hand", "offset_m": [0, 0, 0], "impedance": {"mass": 1}}]},
     r"formation\.links\[0\]\.impedance\.mass: unknown key; did you mean 'mass_kg'\?"),
    ({"drones": ["a", "b"], "links": [*GOOD_LINKS, {"child": "b", "parent": "b", "offset_m": [0, 0, 0]}]},
     r"formation: link 1 \(b -> b\): a drone cannot follow itself"),
    ({"drones": ["a", "b"], "links": GOOD_LINKS}, r"formation: drone\(s\) b have no link"),
    ({"drones": ["a", "b", "c"], "links": [*GOOD_LINKS, {"child": "b", "parent": "c", "offset_m": [0, 0, 0]},
                                           {"child": "c", "parent": "b", "offset_m": [0, 0, 0]}]}, r"formation: cycle"),
    ({"drones": "a", "links": GOOD_LINKS}, r"formation\.drones: must be a list of drone names"),
    ({"drones": ["a"], "links": GOOD_LINKS, "impedance": {"limit_m": -1}}, r"formation\.impedance\.limit_m: must be > 0"),
    ({"builtin": "star"}, r"formation\.builtin: unknown formation 'star'; use one of rhombus, triangle, line, grid"),
    ({"builtin": "grid", "rows": 2}, r"formation\.cols: missing; the grid formation needs cols"),
    ({"builtin": "line", "n": 2, "rows": 3}, r"formation\.rows: unknown key"),
    ({"builtin": "line", "n": 2.5}, r"formation\.n: must be a whole number"),
    ({"builtin": "rhombus", "side_m": "big"}, r"formation\.side_m: must be a number"),
])
def test_broken_formation_configs_name_the_key_and_the_fix(table, message):
    with pytest.raises(ConfigError, match=message):
        formation_from_mapping(table)


def test_a_missing_or_invalid_toml_file_says_what_to_fix(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_formation(tmp_path / "nope.toml")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_formation(write(tmp_path, "[formation\n"))
    with pytest.raises(ConfigError, match=r"no \[formation\] table"):
        load_formation(write(tmp_path, "[other]\nx = 1\n"))
