"""Key presses from a real terminal (a pty) and from a pipe."""

from __future__ import annotations

import os
import termios

import pytest

from swarmtouch.study.keys import EndOfInput, KeyInput


@pytest.fixture
def terminal():
    master, slave = os.openpty()
    yield master, slave
    os.close(master)
    os.close(slave)


def test_keys_arrive_one_by_one_without_enter_and_the_terminal_is_restored(terminal):
    master, slave = terminal
    before = termios.tcgetattr(slave)
    with KeyInput(slave) as keys:
        assert not termios.tcgetattr(slave)[3] & termios.ICANON
        os.write(master, b"5J")
        assert [keys.read(1.0).key, keys.read(1.0).key] == ["5", "j"]
        assert keys.read(0.05) is None
    assert termios.tcgetattr(slave) == before


def test_arrow_and_function_keys_are_not_answers(terminal):
    master, slave = terminal
    with KeyInput(slave) as keys:
        os.write(master, b"\x1b[A\x1bOP\x1b[15~2")
        assert keys.read(1.0).key == "2"


def test_type_ahead_is_discarded(terminal):
    master, slave = terminal
    with KeyInput(slave) as keys:
        os.write(master, b"123")
        assert keys.read(1.0).key == "1"
        keys.discard()
        assert keys.read(0.1) is None
        os.write(master, b"4")
        assert keys.read(1.0).key == "4"


def test_a_key_carries_the_time_it_was_read(terminal):
    import time

    master, slave = terminal
    with KeyInput(slave) as keys:
        os.write(master, b"x")
        before = time.monotonic()
        press = keys.read(1.0)
        assert before <= press.t_s <= time.monotonic()


def test_a_pipe_gives_whole_characters_and_its_end_ends_the_input():
    read_end, write_end = os.pipe()
    with KeyInput(read_end) as keys:
        os.write(write_end, "é".encode()[:1])  # half a character: nothing to answer with yet
        assert keys.read(0.1) is None
        os.write(write_end, "é".encode()[1:] + b"a")
        os.close(write_end)
        assert [keys.read(1.0).key, keys.read(1.0).key] == ["é", "a"]
        with pytest.raises(EndOfInput):
            keys.read(1.0)
    os.close(read_end)
