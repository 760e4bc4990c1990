"""The extremes suite (fem_flag.studies.extremes): every case through the command line.

Each case keeps the contract (exit 0 with strict-JSON finite results and its physics check, exit
3 with breakdown.json naming the reason, or exit 2 with one line naming the key; no traceback, no
hang) and meets its check; the heavy cases are marked slow.  The rows' tolerances are explained
in fem_flag/studies/extreme_cases.py.
"""

import sys
from pathlib import Path

import pytest

from fem_flag.errors import PolymerBlowUp
from fem_flag.io.writers import BreakdownWriter
from fem_flag.studies.extreme_cases import CASES, run_case
from fem_flag.studies.extremes import Outcome, Workspace, contract, strict_json

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def ws(tmp_path_factory):
    """One workspace (and mesh cache) for the module: the cases share the coarse helix mesh."""
    return Workspace(tmp_path_factory.mktemp("extremes"), python=sys.executable, cwd=ROOT, timeout=1200)


@pytest.mark.parametrize("name", [pytest.param(n, marks=[pytest.mark.slow] if slow else [])
                                  for n, (_, slow) in CASES.items()])
def test_extreme(name, ws):
    row = run_case(name, ws)
    assert not row.problems, row.problems
    assert row.ok, f"{row.extreme}: measured {row.measured}; check {row.limit}"


# --- the suite's own machinery can fail -----------------------------------------------------


def test_strict_json_refuses_non_finite(tmp_path):
    path = tmp_path / "r.json"
    path.write_text('{"x": NaN}')
    with pytest.raises(ValueError, match="non-finite"):
        strict_json(path)


@pytest.mark.parametrize("outcome, needle", [
    (Outcome(1, ["Traceback (most recent call last):", "KeyError: 'scene'"], 1.0), "traceback"),
    (Outcome(None, [], 1.0), "hang"),
    (Outcome(3, ["fem-flag: stopped: ..."], 1.0), "breakdown"),
    (Outcome(2, ["fem-flag: error: mesh.h_body = 1"], 1.0), "naming polymer.b"),
])
def test_contract_catches(outcome, needle):
    assert any(needle in p for p in contract(outcome, refused_key="polymer.b" if outcome.rc == 2 else None))


# --- regression: a dumbbell blow-up used to end in KeyError: 'scene' -------------------------


class _March:
    def __init__(self, context):
        self.context, self.series = context, {"t": [0.02], "U": [0.1]}


def test_breakdown_writer_without_a_scene(tmp_path):
    # (the CLI side of this regression is the "b=3.0001-coupled" case: exit 3, breakdown.json with the scene)
    # a prepared set-up run from Python (simulate_coupled) has no scene in the loop's context:
    # the report is still written, with the reason
    path = tmp_path / "breakdown.json"
    BreakdownWriter(path).failed(_March({"newtonian": {}}), PolymerBlowUp(3, "runaway U"))
    data = strict_json(path)
    assert data["reason"] == "runaway U" and data["scene"] is None and data["failed_step"] == 4
