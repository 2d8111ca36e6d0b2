"""One tick's row as its ``ticks.csv`` line and its ``/swarmtouch/tick`` JSON, from one pass.

The row is mostly floats, and turning a float into text is most of what writing it costs: at 50
drones (826 columns) ``csv.writer.writerow`` took 0.21 ms and ``json.dumps`` of the row as a dict
(non-finite values as null) 0.43 ms a tick, each formatting every float again
(bench/bench_runtime.py --micro). Here every value is turned into text once (``str``, in C);
only the few values that are not plain ints or finite floats (strings, None, NaN, booleans)
are formatted one by one, as ``csv`` and ``json`` would (a string's two texts are kept: the
same few recur every tick); the JSON object is the constant keys interleaved with the values. The text is the same, byte for byte, as ``csv.writer`` (the
default dialect: minimal quoting, ``\\r\\n``) and ``json.dumps`` give
(tests/runlog/test_tick_format.py compares them on generated rows).
"""

from __future__ import annotations

import csv
import io
import json
import math
from typing import Any, Sequence

#: What ``str`` gives for the floats JSON writes as null (``math.nan``, ``math.inf``).
_NON_FINITE = frozenset({"nan", "inf", "-inf"})
#: Most strings whose CSV and JSON texts are kept (then the cache starts afresh).
MAX_CACHED_STRINGS = 4096
#: Characters that make ``csv``'s minimal quoting quote a field (default dialect).
_CSV_SPECIAL = (",", '"', "\r", "\n")


def json_value(value: Any) -> Any:
    """``value`` as the run log's JSON holds it: a non-finite float becomes None (null)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _csv_field(value: Any) -> str:
    """One value as ``csv.writer`` writes it in a row of several fields (default dialect)."""
    if value is None:
        return ""
    if isinstance(value, str):
        text = str.__str__(value)  # a str subclass's characters, not its __str__ (an enum's name)
    elif isinstance(value, float):
        text = float.__repr__(value)  # csv writes floats, and their subclasses (numpy's), as plain floats
    else:
        text = str(value)
    if any(c in text for c in _CSV_SPECIAL):
        buffer = io.StringIO()
        csv.writer(buffer).writerow([text, ""])  # two fields: a lone empty field is written as ""
        return buffer.getvalue()[:-3]
    return text


class TickFormat:
    """Formats rows of ``columns`` as CSV lines and JSON objects.

    Parameters
    ----------
    columns : sequence of str
        The row's column names, in order (the JSON object's keys).
    """

    def __init__(self, columns: Sequence[str]) -> None:
        self.columns = tuple(columns)
        self._buffer = io.StringIO()
        self._csv = csv.writer(self._buffer) if len(self.columns) < 2 else None  # csv's own rules for one field
        keys = [json.dumps(c) + ": " for c in self.columns]
        self._parts: list = [None] * (2 * len(keys))
        self._parts[0::2] = ["{" + k if i == 0 else ", " + k for i, k in enumerate(keys)]
        self._types: list = []
        self._special: list[int] = []
        self._texts_of: dict[str, tuple[str, str]] = {}

    def line_and_json(self, values: Sequence[Any]) -> tuple[str, str]:
        """``values`` (one per column) as its CSV line (with ``\\r\\n``) and its JSON object."""
        if self._csv is not None:
            self._buffer.seek(0)
            self._buffer.truncate()
            self._csv.writerow(values)
            return self._buffer.getvalue(), json.dumps({c: json_value(v) for c, v in zip(self.columns, values)})
        texts = list(map(str, values))
        csv_texts = texts[:]
        json_texts = texts[:]
        types = list(map(type, values))
        if types != self._types:  # the columns' types are mostly the same from one tick to the next
            self._types = types
            self._special = [i for i, t in enumerate(types) if t is not float and t is not int]
        texts_of = self._texts_of
        for i in self._special:
            value = values[i]
            if value.__class__ is str:  # the same few strings tick after tick ('', the phase...)
                both = texts_of.get(value)
                if both is None:
                    if len(texts_of) >= MAX_CACHED_STRINGS:
                        texts_of.clear()
                    both = texts_of[value] = (_csv_field(value), json.dumps(value))
                csv_texts[i], json_texts[i] = both
            else:
                csv_texts[i] = _csv_field(value)
                json_texts[i] = json.dumps(json_value(value))
        if "nan" in texts or "inf" in texts or "-inf" in texts:
            for i, text in enumerate(texts):
                if text in _NON_FINITE and type(values[i]) is float:
                    json_texts[i] = "null"
        parts = self._parts
        parts[1::2] = json_texts
        return ",".join(csv_texts) + "\r\n", "".join(parts) + "}"
