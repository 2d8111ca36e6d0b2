"""The harness refuses bad input with a message that says where and what to do."""

from __future__ import annotations

import subprocess


def _harness(artifacts, *args, stdin=""):
    return subprocess.run([str(artifacts.harness), *args], input=stdin, capture_output=True, text=True, timeout=30)


def test_bad_script_line_is_rejected_with_its_line_number(artifacts):
    script = "# comment\n20 00 05 06\n30 0g\n"
    result = _harness(artifacts, "--elf", str(artifacts.elf), "--duration-ms", "10", "--pin", "3", "--script", "-", stdin=script)
    assert result.returncode == 2
    assert "-:3: 'g' is not a hex digit" in result.stderr


def test_script_times_must_not_go_backwards(artifacts):
    result = _harness(artifacts, "--elf", str(artifacts.elf), "--duration-ms", "10", "--pin", "3", "--script", "-",
                      stdin="30 00\n20 00\n")
    assert result.returncode == 2
    assert "-:2: time 20.000 ms is earlier than the line before" in result.stderr


def test_missing_firmware_says_how_to_build_it(artifacts, tmp_path):
    result = _harness(artifacts, "--elf", str(tmp_path / "none.elf"), "--duration-ms", "10", "--pin", "3")
    assert result.returncode == 3
    assert "make -C firmware/glove uno" in result.stderr


def test_bytes_due_before_the_receiver_is_on_are_held_not_lost(artifacts):
    result = _harness(artifacts, "--elf", str(artifacts.elf), "--duration-ms", "5", "--pin", "3", "--script", "-",
                      stdin="0 00 09 06\n")
    assert result.returncode == 0
    lines = result.stdout.splitlines()
    assert any('"type":"warning"' in line and "before the firmware enabled its UART receiver" in line for line in lines)
    assert sum('"type":"rx"' in line for line in lines) == 3
