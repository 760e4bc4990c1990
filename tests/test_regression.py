"""The numbers before and after the code was reorganised: a fresh run of every regression case
(:mod:`regression.cases`) against ``tests/regression/baseline.json``, recorded from the code as it
stood before the cases × models driver.

Tolerances: Newtonian observables 1e-10 relative (the same operator, factorisation and solve;
the direct solver's round-off is ~1e-14, so 1e-10 leaves room only for a change in the summation
order of assembly).  Seeded dumbbell and Oldroyd-B runs: 1e-12 relative on every observable and
series entry.  They are bit-identical when the arithmetic is unchanged; the merged dumbbell step
sums the load block by block for every number of fixed-point iterations, where the old
whole-ensemble path summed it in one pass, which changes round-off only.
"""

from __future__ import annotations

import json
import math

import pytest
from regression.cases import BASELINE, CASES, record

BASE = json.loads(BASELINE.read_text())
NEWTONIAN_RTOL = 1e-10
SEEDED_RTOL = 1e-12


def _close(a: float, b: float, rtol: float) -> bool:
    return a == b or abs(a - b) <= rtol * max(abs(a), abs(b), 1e-300)


def _params(slow: bool):
    return [pytest.param(n, marks=[pytest.mark.slow] if s else []) for n, (_, _, s) in CASES.items() if s == slow]


@pytest.mark.parametrize("name", _params(False) + _params(True))
def test_regression(name, tmp_path_factory):
    new = record(name, cache_dir=tmp_path_factory.getbasetemp() / "regression-meshes")
    old = BASE[name]
    seeded = bool(old["series"])
    rtol = SEEDED_RTOL if seeded else NEWTONIAN_RTOL
    assert set(old["observables"]) <= set(new["observables"]), set(old["observables"]) - set(new["observables"])
    bad = {k: (v, new["observables"][k]) for k, v in old["observables"].items()
           if not _close(v, new["observables"][k], rtol)}
    assert not bad, bad
    for k, v in old["series"].items():
        assert len(new["series"][k]) == len(v), k
        worst = max((abs(a - b) / max(abs(a), abs(b), 1e-300) for a, b in zip(v, new["series"][k])), default=0.0)
        assert worst <= rtol, (k, worst)
    for k, v in old["fields"].items():
        assert new["fields"][k]["size"] == v["size"]
        assert math.isclose(new["fields"][k]["abs_sum"], v["abs_sum"], rel_tol=max(rtol, 1e-10)), k
