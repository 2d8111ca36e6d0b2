"""The build directory's make lock holds across processes (xdist workers, demo worlds)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

from swarmtouch_sim.build_lock import build_dir_lock, lock_path

SIM = Path(__file__).resolve().parent.parent / "sim"

_TAKE_LOCK = textwrap.dedent("""
    import sys
    from swarmtouch_sim.build_lock import build_dir_lock
    print("waiting", flush=True)
    with build_dir_lock(sys.argv[1], sys.argv[2]):
        print("got it", flush=True)
""")


def test_a_second_process_waits_for_the_lock_and_then_gets_it(tmp_path):
    build = tmp_path / "build"
    with build_dir_lock(build, "uno"):
        assert lock_path(build, "uno").exists()
        other = subprocess.Popen([sys.executable, "-c", _TAKE_LOCK, str(build), "uno"], stdout=subprocess.PIPE, text=True,
                                 env=dict(os.environ, PYTHONPATH=str(SIM)))
        try:
            assert other.stdout.readline() == "waiting\n"
            try:
                other.wait(timeout=0.5)
            except subprocess.TimeoutExpired:
                pass
            assert other.poll() is None, "the other process built while this one held the lock"
        except BaseException:
            other.kill()
            other.wait()
            raise
    try:
        assert other.wait(timeout=30) == 0
        assert other.stdout.read() == "got it\n"
    finally:
        other.kill()
        other.wait()
        other.stdout.close()


def test_threads_of_one_process_take_turns(tmp_path):
    import threading

    inside, overlaps = [], []

    def build() -> None:
        with build_dir_lock(tmp_path, "native-tests"):
            overlaps.append(len(inside))
            inside.append(1)
            threading.Event().wait(0.02)
            inside.pop()

    threads = [threading.Thread(target=build) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(10)
    assert overlaps == [0, 0, 0, 0]


def test_another_target_does_not_wait(tmp_path):
    with build_dir_lock(tmp_path, "native-tests"):
        done = subprocess.run([sys.executable, "-c", _TAKE_LOCK, str(tmp_path), "glove_emulator"], capture_output=True,
                              text=True, timeout=30, env=dict(os.environ, PYTHONPATH=str(SIM)))
    assert done.stdout == "waiting\ngot it\n"
