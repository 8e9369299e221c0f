"""Behaviour is unchanged by refactoring (issue #9): the golden CLI outputs.

``tests/golden/golden.json`` was recorded by ``tests/golden/record_golden.py``
before the architecture redesign.  This reruns the same commands and
compares every number to 1e-10 relative (absolute 1e-12 near zero).  Keys
that hold wall-clock timings or solver iteration statistics are skipped;
everything else (strings, booleans, list lengths, key sets) must be equal.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent / "golden"
sys.path.insert(0, str(HERE))
import record_golden  # noqa: E402

RTOL, ATOL = 1e-10, 1e-12
#: keys whose values are timings, machine-dependent by nature
SKIP = {"solve_time_ms", "real_time_factor", "elapsed_s", "run_time_s", "time_s", "wall_time_s"}


def compare(a, b, path="$"):
    """List of differences between golden ``a`` and new ``b``."""
    if isinstance(a, dict) and isinstance(b, dict):
        diffs = []
        ka, kb = set(a) - SKIP, set(b) - SKIP
        if ka != kb:
            diffs.append(f"{path}: keys differ: missing {sorted(ka - kb)}, new {sorted(kb - ka)}")
        for k in sorted(ka & kb):
            diffs += compare(a[k], b[k], f"{path}.{k}")
        return diffs
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: length {len(a)} != {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in compare(x, y, f"{path}[{i}]")]
    if isinstance(a, bool) or isinstance(b, bool) or a is None or b is None:
        return [] if a == b else [f"{path}: {a!r} != {b!r}"]
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        if math.isnan(a) and math.isnan(b):
            return []
        return [] if abs(a - b) <= ATOL + RTOL * abs(a) else [f"{path}: {a!r} != {b!r}"]
    return [] if a == b else [f"{path}: {a!r} != {b!r}"]


@pytest.fixture(scope="module")
def golden():
    return json.loads((HERE / "golden.json").read_text())


@pytest.fixture(scope="module")
def fresh():
    return record_golden.run_all()


def test_golden_keys(golden, fresh):
    assert set(golden) == set(fresh)


@pytest.mark.parametrize("key", sorted(json.loads((HERE / "golden.json").read_text())))
def test_golden_output_unchanged(golden, fresh, key):
    diffs = compare(golden[key], fresh[key], key)
    assert not diffs, "\n".join(diffs[:20]) + (f"\n... {len(diffs)} in all" if len(diffs) > 20
                                               else "")


def test_compare_detects_a_change():
    assert compare({"a": [1.0, "x"]}, {"a": [1.0 + 1e-8, "x"]})
    assert not compare({"a": [1.0, "x"], "solve_time_ms": 1}, {"a": [1.0, "x"]})
