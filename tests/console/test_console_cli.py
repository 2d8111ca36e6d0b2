"""``--console`` and ``--console-host`` on the command line: bad values and a taken port are one
clear line and a non-zero exit before anything starts."""

from __future__ import annotations

import socket

import pytest

from swarmtouch.cli import main


@pytest.mark.parametrize("command", [["demo"], ["run", "--config", "nonexistent.toml"]])
@pytest.mark.parametrize("options, message", [
    (["--console", "70000"], "--console 70000: a TCP port is 0..65535"),
    (["--console", "--console-host", "my-laptop"], "--console-host 'my-laptop': give an IP address"),
])
def test_bad_console_options_are_usage_errors(command, options, message, capsys, tmp_path):
    assert main([*command, *options]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err


def test_a_taken_port_refuses_the_demo_before_anything_starts(capsys, tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(["demo", "--console", str(port), "--runs", str(tmp_path / "runs")]) == 1
    err = capsys.readouterr().err
    assert f"127.0.0.1:{port}" in err and "--console PORT" in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


def test_console_option_defaults_to_port_8080():
    from swarmtouch.cli import build_parser

    args = build_parser().parse_args(["demo", "--console"])
    assert args.console == 8080 and args.console_host == "127.0.0.1"
    assert build_parser().parse_args(["demo"]).console is None
