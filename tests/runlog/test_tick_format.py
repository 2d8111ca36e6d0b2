"""The one-pass tick format writes the very text ``csv.writer`` and ``json.dumps`` wrote before it:
the same ``ticks.csv`` lines and the same ``/swarmtouch/tick`` messages, byte for byte."""

from __future__ import annotations

import csv
import enum
import io
import json
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmtouch.runlog.tick_format import TickFormat, json_value
from swarmtouch.runtime import record
from swarmtouch.controller.formation import grid


class _Shape(str, enum.Enum):
    FLAT = "flat"


class _Bit(enum.IntEnum):
    ON = 1


def _reference(columns, values) -> tuple[str, str]:
    """What the writer did before: ``csv.writer.writerow`` and ``json.dumps`` of the row as a dict."""
    buffer = io.StringIO()
    csv.writer(buffer).writerow(values)
    return buffer.getvalue(), json.dumps({c: json_value(v) for c, v in zip(columns, values)})


VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-2**70, 2**70), st.booleans(), st.none(),
    st.text(max_size=8), st.sampled_from(["", "guidance", "a,b", 'say "hi"', "two\nlines", "cr\r", "nan", "inf",
                                          "-inf", "null", "é", "☃", _Shape.FLAT, _Bit.ON]),
    st.floats(allow_nan=True, allow_infinity=True).map(np.float64),
)


@settings(max_examples=400, deadline=None)
@given(st.lists(VALUES, min_size=1, max_size=12), st.data())
def test_same_text_as_csv_and_json_on_generated_rows(values, data):
    columns = data.draw(st.lists(st.text(max_size=6), min_size=len(values), max_size=len(values), unique=True))
    assert TickFormat(columns).line_and_json(values) == _reference(columns, values)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.lists(VALUES, min_size=5, max_size=5), min_size=2, max_size=30))
def test_one_formatter_keeps_the_same_text_row_after_row(rows):
    """What it keeps between rows (the columns' types, the texts of strings) never shows."""
    columns = ["a", "b", "c", "d", "e"]
    fmt = TickFormat(columns)
    for values in rows + rows[::-1]:
        assert fmt.line_and_json(values) == _reference(columns, values)


def test_same_text_on_the_runtimes_rows_of_fifty_drones():
    formation = grid(5, 10, spacing_m=0.3)
    columns = record.columns(formation)
    fmt = TickFormat(columns)
    rng = np.random.default_rng(16)
    for k in range(50):
        n = formation.n_drones
        state = record.TickState(
            k / 80, "guidance" if k % 7 else "hold", rng.normal(size=3) if k % 5 else None,
            np.where(rng.random((n, 1)) < 0.1, np.nan, rng.normal(size=(n, 3))),
            rng.normal(size=(n, 3)) if k % 3 else None, None, "extended" if k % 11 == 0 else "",
            latency_ms=float(rng.random()), period_ms=math.nan if k == 0 else 12.5, overrun=bool(k % 13 == 0),
            vbat_v=np.where(rng.random(n) < 0.2, np.nan, 3.7 + rng.random(n)),
            supervisor_bits=[None if i % 9 == 0 else int(i) for i in range(n)])
        values = record.row(state, formation)
        assert len(values) == len(columns) == 826
        assert fmt.line_and_json(values) == _reference(columns, values)


def test_one_column_rows_follow_csvs_rule_for_a_lone_field():
    fmt = TickFormat(["phase"])
    for values in ([""], [None], ["guidance"], [math.nan]):
        assert fmt.line_and_json(values) == _reference(["phase"], values)
