"""The numbers before and after the code was reorganised: a fresh run of every regression case
(:mod:`regression.cases`) against ``tests/regression/baseline.json``, recorded from the code as it
stood before the cases × models driver, each case in a fresh process on stored meshes (the
module doc of :mod:`regression.cases` says why).

Tolerances: Newtonian observables 1e-10 relative (the same operator, factorisation and solve;
the direct solver's round-off is ~1e-14, so 1e-10 leaves room only for a change in the summation
order of assembly).  Seeded dumbbell and Oldroyd-B runs: 1e-10 relative on every observable and
series entry (1e-12 on the machine the baseline was recorded on; see below).  Observables whose
exact value is zero (a rotating helix's axial force, a reciprocity error) are round-off: they are
compared absolutely, to 1e-13 of the case's largest observable.

Across CPUs: on an AMD EPYC machine the unchanged code (the revision before this tolerance,
run from its own checkout) missed the 1e-12 bounds by round-off only — the Oldroyd-B series by up
to 2.4e-12 relative, a dumbbell standard error by 1.6e-12, and the zero observables (2e-15 against
7e-15) — MKL choosing other kernels, and so another summation order, on another CPU.  1e-10 is
that spread with a margin of forty and still six orders below what a change of the physics or of
the seeded streams moves (1e-4 and more).  The dumbbell runs are bit-identical (the merged step sums the load block by block
for every number of fixed-point iterations; with the cases' 500 dumbbells there is one block, as in
the old whole-ensemble pass).  The Oldroyd-B stress form moved by up to 5e-14: the shared penalty
torque uses the Newtonian core's summation order in 3-D, and the lagged-LU back-solve of the
stress operator now runs on one MKL thread (its threaded solve differed between calls by ~1e-13,
which made resumed runs differ from uninterrupted ones).  1e-12 bounds that with a margin of
twenty.

The three seeded dumbbell cases (helix-hookean, helix-fene, spheroid-hookean) were re-recorded when
the step noise became the counter-based per-dumbbell stream (``fem_flag.kernels.philox``): a
different random stream of the same law, so their numbers moved by their statistical error only —
checked with ``regression/seed_spread.py`` (six more seeds each, old and new code): every
re-recorded observable is within 0.9 seed-to-seed standard deviations of the old one (README,
Performance).  The other cases were not re-recorded and still pass at their tolerances.

When the second-order Strang step became the log form's default, helix-oldroyd-log set
``polymer.log_splitting = "lie"`` (the scheme it was recorded with, still bit-identical; it moved to
the slow selection, as did its checkpoint-resume test, to keep the default one within its time) and
helix-oldroyd-strang, the same scene at the new default, was added, recorded from that revision.
"""

from __future__ import annotations

import json
import math

import pytest
from regression.cases import BASELINE, CASES, record_fresh, unpack_meshes

BASE = json.loads(BASELINE.read_text())
NEWTONIAN_RTOL = 1e-10
SEEDED_RTOL = 1e-10
#: Round-off zeros are compared absolutely, to this fraction of the case's largest observable.
ZERO_ATOL = 1e-13
#: Field sums (a check that the fields written to VTU are the same fields): three fresh runs of the
#: unchanged code gave the sheet's Oldroyd-B pressure sum to within 2e-10 relative (the threaded
#: factorisation's last bits in a nearly singular pressure block), while every observable and series
#: was bit-identical; 1e-8 is that run-to-run spread with a margin.
FIELD_RTOL = 1e-8


def _close(a: float, b: float, rtol: float) -> bool:
    return a == b or abs(a - b) <= rtol * max(abs(a), abs(b), 1e-300)


def _params(slow: bool):
    return [pytest.param(n, marks=[pytest.mark.slow] if s else []) for n, (_, _, s) in CASES.items() if s == slow]


@pytest.fixture(scope="module")
def meshes(tmp_path_factory):
    return unpack_meshes(tmp_path_factory.mktemp("regression-meshes"))


@pytest.mark.parametrize("name", _params(False) + _params(True))
def test_regression(name, meshes):
    new = record_fresh(name, meshes)
    old = BASE[name]
    seeded = bool(old["series"])
    rtol = SEEDED_RTOL if seeded else NEWTONIAN_RTOL
    assert set(old["observables"]) <= set(new["observables"]), set(old["observables"]) - set(new["observables"])
    scale = max(abs(v) for v in old["observables"].values())
    atol = ZERO_ATOL * scale
    bad = {k: (v, new["observables"][k]) for k, v in old["observables"].items()
           if not (_close(v, new["observables"][k], rtol)
                   or (abs(v) <= atol and abs(new["observables"][k]) <= atol))}
    assert not bad, bad
    for k, v in old["series"].items():
        assert len(new["series"][k]) == len(v), k
        worst = max((abs(a - b) / max(abs(a), abs(b), 1e-300) for a, b in zip(v, new["series"][k])), default=0.0)
        assert worst <= rtol, (k, worst)
    for k, v in old["fields"].items():
        assert new["fields"][k]["size"] == v["size"]
        assert math.isclose(new["fields"][k]["abs_sum"], v["abs_sum"], rel_tol=FIELD_RTOL), k
