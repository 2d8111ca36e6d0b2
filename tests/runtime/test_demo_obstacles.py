"""`swarmtouch demo --obstacles`: the real runtime flies the simulated swarm round obstacles that
the fake Motive streams as rigid bodies, and the world itself says no drone touched one."""

from __future__ import annotations

import numpy as np
import pytest

from tests.runtime.runtime_testkit import DRONES, QUICK_FLIGHT, QUICK_LINK, demo

# In the sweep's lanes (drone 1 runs along x = 0.5, drone 4 along x = -0.21, from y = 0.6 to
# -0.6) and clear of the takeoff spots and the approach.
OBSTACLES_CSV = "name,x_m,y_m,radius_m\npost_a,0.5,0.0,0.15\npost_b,-0.2,-0.3,0.15\n"


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    root = tmp_path_factory.mktemp("demo_obstacles")
    path = root / "obstacles.csv"
    path.write_text(OBSTACLES_CSV)
    # The world starts each drone under its formation slot, so the way up passes no post: quick.
    # 8 s of guidance: post_b only pushes a goal on the sweep back (5.5-8 s in; 5 s were too short).
    return demo(root, guidance_s=8.0, obstacles=path, glove=False, flight=QUICK_FLIGHT, swarm_link=QUICK_LINK)


def test_the_swarm_flies_round_streamed_obstacles_with_no_collision(flown):
    assert flown.result.ok and flown.summary()["faults"] == [], flown.summary()["faults"]
    for drone in DRONES:
        assert not flown.truth[f"{drone}_collision"].any(), f"{drone} flew into an obstacle"
        assert not flown.truth[f"{drone}_crashed"].any()


def test_the_obstacles_were_tracked_and_pushed_the_goals(flown):
    (event,) = flown.run.events_of("obstacles")
    assert [o["name"] for o in event["obstacles"]] == ["post_a", "post_b"]
    assert all(o["body"] == o["name"] for o in event["obstacles"])
    guidance = flown.run.column("phase") == "guidance"
    pushed_by = {str(v) for d in DRONES for v in flown.run.column(f"obstacle_{d}")[guidance]}
    assert {"post_a", "post_b"} <= pushed_by, pushed_by
    centres = np.array([[0.5, 0.0], [-0.2, -0.3]])
    for drone in DRONES:
        goals = np.column_stack([flown.run.column(f"goal_{drone}_{a}_m")[guidance] for a in "xy"])
        gaps = np.sqrt(((goals[:, None, :] - centres[None]) ** 2).sum(axis=2))
        assert gaps.min() >= 0.15 + 0.25 - 1e-3, f"{drone}'s goal came inside the demo's 0.25 m margin"


def test_the_plots_draw_the_obstacles_from_above(flown, tmp_path):
    from swarmtouch.runtime.plots import obstacles_of, plot_run

    placed = obstacles_of(flown.run)
    assert [o["center_m"] for o in placed] == [[0.5, 0.0], [-0.2, -0.3]]  # where the fake Motive put them
    assert all(o["margin_m"] == 0.25 and o["radius_m"] == 0.15 for o in placed)
    written = {p.name for p in plot_run(flown.result.run_dir, tmp_path)}
    assert "fig5_obstacles.png" in written
    assert (tmp_path / "fig5_obstacles.png").stat().st_size > 20_000


def test_demo_takes_an_obstacle_file_and_counts_the_worlds_collision_flags(tmp_path, capsys):
    from swarmtouch import cli
    from swarmtouch.commands.demo import _obstacle_collisions

    with pytest.raises(SystemExit) as exit_:
        cli.main(["demo", "--help"])
    assert exit_.value.code == 0 and "--obstacles" in capsys.readouterr().out
    truth = tmp_path / "world_truth.csv"
    truth.write_text("t_s,cf1_x_m,cf1_crashed,cf1_collision,cf2_collision\n0.0,1.0,0,0,0\n0.02,1.0,0,3,0\n0.04,1.0,1,1,2\n")
    assert _obstacle_collisions(truth) == 3
