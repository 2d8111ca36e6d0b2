"""A TOC cache for cflib that never runs code from its files, in a directory only we can write.

cflib's own ``TocCache`` decodes every element of a cache file with
``eval(obj['__class__'])()``: anyone who can write a ``<crc>.json`` file into the cache directory
runs code in our process the next time a drone with that TOC CRC connects. :class:`SafeTocCache`
reads and writes the same files (cflib's JSON format, so caches stay interchangeable) but
parses them strictly, with no ``eval``: exactly the two TOC element classes cflib knows, exactly
their fields, with types, TOC entry types and access values a Crazyflie can report. A file
that does not pass is ignored with a warning naming it; cflib then downloads the TOC and the
file is rewritten. The directory itself must be ours and not writable by group or others
(:func:`open_toc_cache` refuses it otherwise), and so must each file we read, so nobody can
swap a file between our check and our read.

It is installed into each ``Crazyflie`` in place of cflib's cache (:func:`install_toc_cache`).
"""

from __future__ import annotations

import json
import logging
import os
import stat
import tempfile
import threading
from pathlib import Path
from typing import Any

from cflib.crazyflie import Crazyflie
from cflib.crazyflie.log import LogTocElement
from cflib.crazyflie.param import ParamTocElement

from swarmtouch.links.crazyflie.config import SwarmLinkError

logger = logging.getLogger(__name__)

# A full Crazyflie 2.1 log + parameter TOC is about 300 kB as cflib writes it (indented JSON).
MAX_CACHE_FILE_BYTES = 4 * 1024 * 1024
# Crazyflie group and variable names are C identifiers of at most ~30 characters.
MAX_NAME_CHARS = 64

_COMMON_FIELDS = ("__class__", "ident", "group", "name", "ctype", "pytype", "access")
# class name -> (class, exact field set, allowed access values, allowed (ctype, pytype) pairs)
_ELEMENT_KINDS: dict[str, tuple[type, frozenset[str], frozenset[int], frozenset[tuple[str, str]]]] = {
    "LogTocElement": (LogTocElement, frozenset(_COMMON_FIELDS), frozenset({0, 0x10}),
                      frozenset((t[0], t[1]) for t in LogTocElement.types.values())),
    "ParamTocElement": (ParamTocElement, frozenset(_COMMON_FIELDS + ("extended",)),
                        frozenset({ParamTocElement.RW_ACCESS, ParamTocElement.RO_ACCESS}),
                        frozenset((t[0], t[1]) for t in ParamTocElement.types.values())),
}


class TocCacheRefused(SwarmLinkError):
    """The TOC cache directory is unsafe (others may write it); the message says the fix."""


class InvalidCacheFile(ValueError):
    """A cache file is not a TOC exactly as cflib writes it."""


def _writable_by_others(st: os.stat_result) -> bool:
    return bool(st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)) or st.st_uid != os.getuid()


def open_toc_cache(directory: str | os.PathLike[str]) -> "SafeTocCache":
    """The cache in ``directory`` (created, mode 0700, if missing), after checking it is safe.

    Raises
    ------
    TocCacheRefused
        When the directory is not a directory, is not ours, or group or others may write it.
    """
    path = Path(directory)
    try:
        try:
            path.mkdir(mode=0o700, parents=True)
        except FileExistsError:
            pass  # a directory (checked below) or a file (refused below)
        st = path.stat()
    except OSError as exc:
        raise TocCacheRefused(f"toc_cache_dir {str(path)!r}: cannot create or read it ({exc.strerror}); "
                              "choose a directory of your own, or leave toc_cache_dir unset") from None
    if not stat.S_ISDIR(st.st_mode):
        raise TocCacheRefused(f"toc_cache_dir {str(path)!r} is not a directory; choose a directory "
                              "of your own, or leave toc_cache_dir unset")
    if _writable_by_others(st):
        raise TocCacheRefused(
            f"toc_cache_dir {str(path)!r} may be written by other users (mode {stat.S_IMODE(st.st_mode):04o}, "
            f"owner uid {st.st_uid}, you are uid {os.getuid()}), and a planted cache file would be trusted "
            f"when the drones connect; run 'chmod go-w {path}' (it must also be yours), or choose "
            "another toc_cache_dir")
    return SafeTocCache(path)


def install_toc_cache(cf: Crazyflie, cache: "SafeTocCache") -> Crazyflie:
    """Make ``cf`` use ``cache`` instead of cflib's own (``eval``-ing) TOC cache."""
    if not hasattr(cf, "_toc_cache"):
        raise SwarmLinkError("this cflib version keeps its TOC cache elsewhere, so SwarmTouch cannot "
                             "install its safe cache; leave toc_cache_dir unset")
    cf._toc_cache = cache
    return cf


class SafeTocCache:
    """cflib's ``fetch``/``insert`` TOC-cache interface over a directory, with strict parsing.

    Parameters
    ----------
    directory
        A directory checked by :func:`open_toc_cache`.
    """

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self._lock = threading.Lock()
        self._warned: set[Path] = set()

    def _file(self, crc: int) -> Path:
        return self.directory / f"{crc:08X}.json"

    def fetch(self, crc: int) -> dict[str, dict[str, Any]] | None:
        """The TOC cached for ``crc``, or None (missing or rejected file: cflib downloads it)."""
        path = self._file(crc)
        try:
            return _load(path)
        except FileNotFoundError:
            return None
        except Exception as exc:  # noqa: BLE001 - any bad file only costs the cache, never the connect
            with self._lock:
                first = path not in self._warned
                self._warned.add(path)
            if first:
                logger.warning("TOC cache file %s ignored (%s); the TOC is downloaded from the drone "
                               "and the file rewritten", path, exc)
            return None

    def insert(self, crc: int, toc: dict[str, dict[str, Any]]) -> None:
        """Write ``toc`` for ``crc`` atomically (mode 0600); a failure only costs the cache."""
        path = self._file(crc)
        try:
            text = json.dumps(toc, indent=2, default=_encode)
            fd, tmp = tempfile.mkstemp(dir=self.directory, prefix=".toc-", suffix=".tmp")
            try:
                with os.fdopen(fd, "w") as out:
                    out.write(text)
                os.replace(tmp, path)
            except BaseException:
                os.unlink(tmp)
                raise
        except (OSError, TypeError, ValueError) as exc:
            logger.warning("could not save the TOC cache file %s: %s", path, exc)
            return
        with self._lock:
            self._warned.discard(path)
        logger.info("saved TOC cache file %s", path)


def _encode(element: object) -> dict[str, Any]:
    """cflib's JSON form of a TOC element (as its ``TocCache._encoder`` writes it)."""
    if not isinstance(element, (LogTocElement, ParamTocElement)):
        raise TypeError(f"{element!r} is not a TOC element")
    out = {"__class__": type(element).__name__}
    out.update({f: getattr(element, f) for f in _COMMON_FIELDS[1:]})
    if isinstance(element, ParamTocElement):
        out["extended"] = element.extended
    return out


def _load(path: Path) -> dict[str, dict[str, Any]]:
    fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise InvalidCacheFile("not a regular file")
        if _writable_by_others(st):
            raise InvalidCacheFile(f"other users may write it (mode {stat.S_IMODE(st.st_mode):04o}, "
                                   f"owner uid {st.st_uid})")
        raw = f.read(MAX_CACHE_FILE_BYTES + 1)
    if len(raw) > MAX_CACHE_FILE_BYTES:
        raise InvalidCacheFile(f"larger than {MAX_CACHE_FILE_BYTES} bytes")
    try:
        data = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InvalidCacheFile(f"not JSON: {exc}") from None
    return _parse_toc(data)


def _parse_toc(data: object) -> dict[str, dict[str, Any]]:
    if not isinstance(data, dict) or not data:
        raise InvalidCacheFile("not a non-empty object of TOC groups")
    toc: dict[str, dict[str, Any]] = {}
    kinds, idents = set(), set()
    for group, entries in data.items():
        if not isinstance(entries, dict) or not entries:
            raise InvalidCacheFile(f"group {group!r} is not a non-empty object of TOC elements")
        for name, obj in entries.items():
            element = _parse_element(obj, group, name)
            kinds.add(type(element))
            if element.ident in idents:
                raise InvalidCacheFile(f"{group}.{name}: id {element.ident} used twice")
            idents.add(element.ident)
            toc.setdefault(group, {})[name] = element
    if len(kinds) != 1:
        raise InvalidCacheFile("mixes log and parameter TOC elements")
    return toc


def _is_name(value: object) -> bool:
    return (isinstance(value, str) and 0 < len(value) <= MAX_NAME_CHARS and value.isprintable()
            and "." not in value)


def _parse_element(obj: object, group: str, name: str) -> object:
    where = f"{group}.{name}"
    if not isinstance(obj, dict):
        raise InvalidCacheFile(f"{where} is not a TOC element object")
    class_name = obj.get("__class__")
    kind = _ELEMENT_KINDS.get(class_name) if isinstance(class_name, str) else None
    if kind is None:
        raise InvalidCacheFile(f"{where}: __class__ {obj.get('__class__')!r} is not "
                               f"one of {sorted(_ELEMENT_KINDS)}")
    cls, fields, accesses, types = kind
    if set(obj) != fields:
        raise InvalidCacheFile(f"{where}: fields {sorted(obj)} are not exactly {sorted(fields)}")
    ident, access = obj["ident"], obj["access"]
    if type(ident) is not int or not 0 <= ident <= 0xFFFF:
        raise InvalidCacheFile(f"{where}: ident {ident!r} is not an integer 0..65535")
    if not (_is_name(group) and _is_name(name) and obj["group"] == group and obj["name"] == name):
        raise InvalidCacheFile(f"{where}: group/name do not match its place or are not plain names")
    if (obj["ctype"], obj["pytype"]) not in types:
        raise InvalidCacheFile(f"{where}: type ({obj['ctype']!r}, {obj['pytype']!r}) is not a "
                               f"{cls.__name__} type")
    if type(access) is not int or access not in accesses:
        raise InvalidCacheFile(f"{where}: access {access!r} is not one of {sorted(accesses)}")
    element = cls()
    element.ident, element.group, element.name = ident, group, name
    element.ctype, element.pytype, element.access = obj["ctype"], obj["pytype"], access
    if cls is ParamTocElement:
        if type(obj["extended"]) is not bool:
            raise InvalidCacheFile(f"{where}: extended {obj['extended']!r} is not true or false")
        element.extended = obj["extended"]
    return element
