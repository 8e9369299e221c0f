"""Record the golden outputs that the architecture redesign (issue #9) must keep.

Run from anywhere: ``python tests/golden/record_golden.py``.  It runs the CLI
in-process and writes ``tests/golden/golden.json`` with, for every catalogue
specimen, the ``trim --json``, ``linearize --json`` and ``report`` JSON, one
``closed-loop --json`` per controller and one ``discover --json`` on the
three flight CSVs stored beside this script (``flight_*.csv``: generated once
with a hidden LEV gain, then kept as files so that the golden record does not
depend on the generator it may be checking).

``tests/test_golden.py`` reruns the same commands and compares every number
to 1e-10 relative (timings and solver statistics aside).
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
SPECIMENS = ("samara-1", "samara-2", "samara-3", "samara-4", "samara-5",
             "norberg", "holden-1", "holden-2")
CLOSED_LOOPS = {
    "open": ["norberg", "--controller", "open", "--scenario", "gust", "--t-end", "2.5"],
    "lqr": ["norberg", "--controller", "lqr", "--scenario", "heave-step", "--t-end", "2.5"],
    "mpc": ["norberg", "--controller", "mpc", "--scenario", "pitch-step", "--t-end", "2.5"],
}
FLIGHTS = [HERE / f"flight_{k}.csv" for k in range(3)]


def make_flights():
    """Write the three stored flights (only when they are missing)."""
    from samara_ctrl.flightdata import generate_flight
    x0s = [None, [0.6, 0.0, 30.0, -0.3], [0.3, 0.0, 80.0, -0.8]]
    for k, (path, x0) in enumerate(zip(FLIGHTS, x0s)):
        if not path.exists():
            generate_flight("norberg", "lev_lift", t_end=1.5, seed=10 + k, x0=x0,
                            noise=0.01).to_csv(path)


def _cli(*argv):
    from samara_ctrl.cli import main
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = main([str(a) for a in argv])
    if rc not in (0, 3):                 # 3: ran, negative verdict (open-loop criteria FAIL)
        raise RuntimeError(f"samara-ctrl {' '.join(map(str, argv))} exited {rc}")
    return out.getvalue()


def run_all() -> dict:
    """Run every golden command; return ``{key: parsed JSON}``."""
    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for s in SPECIMENS:
            res[f"trim/{s}"] = json.loads(_cli("trim", s, "--json"))
            res[f"linearize/{s}"] = json.loads(_cli("linearize", s, "--json"))
            _cli("report", s, "--out", tmp / s)
            res[f"report/{s}"] = json.loads((tmp / s / "report.json").read_text())
        for name, argv in CLOSED_LOOPS.items():
            out = tmp / f"cl_{name}.json"
            _cli("closed-loop", *argv, "--json", out)
            res[f"closed-loop/{name}"] = json.loads(out.read_text())
        out = tmp / "discover.json"
        _cli("discover", "norberg", *FLIGHTS, "--quiet", "--json", out)
        res["discover/lev_lift"] = json.loads(out.read_text())
    return res


if __name__ == "__main__":
    # ``record_golden.py [PREFIX ...]``: rewrite only the records whose key starts with
    # one of the prefixes (e.g. ``closed-loop/mpc``), keeping the others as recorded.
    make_flights()
    data = run_all()
    out = HERE / "golden.json"
    if len(sys.argv) > 1 and out.exists():
        old = json.loads(out.read_text())
        data = {k: (data[k] if any(k.startswith(p) for p in sys.argv[1:]) else old.get(k, data[k]))
                for k in data}
    out.write_text(json.dumps(data, indent=0, sort_keys=True))
    print(f"wrote {out} ({len(data)} records)", file=sys.stderr)
