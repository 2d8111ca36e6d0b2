"""The TOC cache never runs code from a cache file, and refuses a directory others may write.

Real cflib connects to the simulated swarm over UDP (lockstep clock: TOC downloads are fast).
"""

from __future__ import annotations

import json
import logging
import os
import re

import pytest

from swarmtouch.links.crazyflie import CrazyflieSwarmLink, SwarmLinkConfig, TocCacheRefused
from swarmtouch.links.crazyflie.toc_cache import open_toc_cache


def connect_once(swarm, cache_dir) -> tuple[int, CrazyflieSwarmLink]:
    """Connect the swarm with ``cache_dir``; returns the log-port packets drone 0 received."""
    before = swarm.counters(0).rx_by_port.get("log", 0)
    link = CrazyflieSwarmLink(swarm.uris, SwarmLinkConfig(connect_timeout_s=10.0, telemetry_period_ms=0,
                                                          toc_cache_dir=str(cache_dir)))
    try:
        report = link.connect()
        assert report.connected == (0,), report.summary()
    finally:
        link.close()
    return swarm.counters(0).rx_by_port.get("log", 0) - before, link


def cache_files(cache_dir) -> list:
    return sorted(p for p in cache_dir.iterdir() if re.fullmatch(r"[0-9A-F]{8}\.json", p.name))


def test_cache_is_written_in_cflibs_format_and_used_on_the_next_connect(make_swarm, tmp_path):
    swarm = make_swarm(1, clock="lockstep")
    cache = tmp_path / "toc"
    first, _ = connect_once(swarm, cache)
    files = cache_files(cache)
    assert len(files) == 2  # the log TOC and the parameter TOC
    assert oct(cache.stat().st_mode & 0o777) == oct(0o700)
    assert all(f.stat().st_mode & 0o077 == 0 for f in files)
    kinds = {next(iter(next(iter(json.loads(f.read_text()).values())).values()))["__class__"] for f in files}
    assert kinds == {"LogTocElement", "ParamTocElement"}
    second, _ = connect_once(swarm, cache)
    assert first > 20 and second <= 2, (first, second)  # the second came from the cache


@pytest.mark.parametrize("attack", ["eval_class", "extra_field", "wrong_type", "unhashable_class"])
def test_a_planted_cache_file_never_runs_and_the_connect_rebuilds_it(attack, make_swarm, tmp_path, caplog):
    swarm = make_swarm(1, clock="lockstep")
    cache = tmp_path / "toc"
    connect_once(swarm, cache)
    marker = tmp_path / "pwned"
    payload = f"__import__('pathlib').Path({str(marker)!r}).write_text('x') or LogTocElement"
    for path in cache_files(cache):  # poison every element of every file
        toc = json.loads(path.read_text())
        for group in toc.values():
            for element in group.values():
                if attack == "eval_class":
                    element["__class__"] = payload
                elif attack == "unhashable_class":
                    element["__class__"] = [payload]
                elif attack == "extra_field":
                    element["__init__"] = payload
                else:
                    element["ctype"] = "uint8_t; " + payload
        path.write_text(json.dumps(toc))
    caplog.set_level(logging.WARNING, logger="swarmtouch.links.crazyflie.toc_cache")
    downloads, _ = connect_once(swarm, cache)
    assert not marker.exists(), "code from a cache file ran"
    assert downloads > 20  # the TOCs were downloaded again
    ignored = [r.getMessage() for r in caplog.records if "ignored" in r.getMessage()]
    assert {str(p) for p in cache_files(cache)} <= {m.split()[3] for m in ignored}, ignored
    for path in cache_files(cache):  # rebuilt: clean again
        assert "pwned" not in path.read_text()
    assert connect_once(swarm, cache)[0] <= 2


def test_a_group_writable_cache_file_is_not_trusted(make_swarm, tmp_path, caplog):
    swarm = make_swarm(1, clock="lockstep")
    cache = tmp_path / "toc"
    connect_once(swarm, cache)
    for path in cache_files(cache):
        path.chmod(0o666)
    caplog.set_level(logging.WARNING, logger="swarmtouch.links.crazyflie.toc_cache")
    assert connect_once(swarm, cache)[0] > 20
    assert any("other users may write it" in r.getMessage() for r in caplog.records)


@pytest.mark.parametrize("mode", [0o770, 0o777, 0o757])
def test_a_cache_directory_others_may_write_is_refused_before_connecting(mode, make_swarm, tmp_path):
    swarm = make_swarm(1, clock="lockstep")
    cache = tmp_path / "shared"
    cache.mkdir()
    cache.chmod(mode)
    link = CrazyflieSwarmLink(swarm.uris, SwarmLinkConfig(toc_cache_dir=str(cache)))
    with pytest.raises(TocCacheRefused) as err:
        link.connect()
    text = str(err.value)
    assert str(cache) in text and f"{mode:04o}" in text and "chmod go-w" in text
    assert swarm.counters(0).rx_by_port.get("log", 0) == 0  # nothing was sent to the drone


def test_a_cache_path_that_is_a_file_is_refused(tmp_path):
    path = tmp_path / "not-a-dir"
    path.write_text("")
    with pytest.raises(TocCacheRefused, match="is not a directory"):
        open_toc_cache(path)


def test_a_cache_directory_owned_by_someone_else_is_refused(tmp_path):
    if os.getuid() == 0:  # root (as in CI containers): give a directory away
        theirs = tmp_path / "theirs"
        theirs.mkdir(mode=0o755)
        os.chown(theirs, 65534, 65534)
        owner = 65534
    else:
        theirs, owner = "/", 0
    with pytest.raises(TocCacheRefused, match=f"owner uid {owner}"):
        open_toc_cache(theirs)


def _element(cls="LogTocElement", ident=0, group="pm", name="vbat", **extra):
    out = {"__class__": cls, "ident": ident, "group": group, "name": name, "ctype": "float",
           "pytype": "<f", "access": 0}
    return {**out, **extra}


GOOD = {"pm": {"vbat": _element(), "state": _element(ident=1, name="state")}}
BAD = {
    "truncated": '{"pm": {"vbat": {"__class__": "LogTocElem',
    "not_an_object": "[1, 2]",
    "empty": "{}",
    "mixed_kinds": {"pm": {"vbat": _element(), "x": _element("ParamTocElement", 1, name="x", extended=False)}},
    "duplicate_id": {"pm": {"vbat": _element(), "state": _element(name="state")}},
    "name_mismatch": {"pm": {"vbat": _element(name="other")}},
    "bool_ident": {"pm": {"vbat": _element(ident=True)}},
    "unknown_type": {"pm": {"vbat": _element(ctype="float", pytype="<d")}},
    "bad_access": {"pm": {"vbat": _element(access=3)}},
    "param_without_extended": {"pm": {"vbat": _element("ParamTocElement")}},
}


def _write(cache_dir, crc, content):
    path = cache_dir / f"{crc:08X}.json"
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    path.chmod(0o600)
    return path


def test_a_well_formed_cache_file_loads_as_cflib_elements(tmp_path):
    from cflib.crazyflie.log import LogTocElement

    cache = open_toc_cache(tmp_path / "toc")
    _write(cache.directory, 0x1234, GOOD)
    toc = cache.fetch(0x1234)
    assert isinstance(toc["pm"]["vbat"], LogTocElement) and toc["pm"]["state"].ident == 1
    assert cache.fetch(0x9999) is None  # no file: cflib downloads the TOC


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_malformed_cache_file_is_ignored_with_a_warning_naming_it(case, tmp_path, caplog):
    cache = open_toc_cache(tmp_path / "toc")
    path = _write(cache.directory, 0xABCD, BAD[case])
    caplog.set_level(logging.WARNING, logger="swarmtouch.links.crazyflie.toc_cache")
    assert cache.fetch(0xABCD) is None
    assert any(str(path) in r.getMessage() for r in caplog.records)
