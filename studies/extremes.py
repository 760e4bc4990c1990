"""The extremes suite as a table (issue: speed for accuracy, item 5).

Every scene parameter at the ends of its range — De, Gd, b, γ, ε, dt, r_f, pitch angle, spheroid
aspect, box size, dumbbell count, sheet amplitude — run through the command line as a user would,
each case ending in its physics check against a known limit, a named stop (exit 3 with
breakdown.json) or a one-line refusal naming the key (exit 2); never a traceback, a hang or a
non-finite number in a file.  The cases and their tolerances are in
:mod:`fem_flag.studies.extreme_cases`; ``tests/test_extremes.py`` runs the same cases.

    python studies/extremes.py                    # every case, ~40 min on 2 shared cores
    python studies/extremes.py --cases b=3 Gd=3   # some
    python studies/extremes.py --cases b=3 --keep # rerun some, keep the other rows of extremes.json

Writes ``studies/results/extremes.json`` and ``extremes.md`` (the README's Extremes table).

From a test or a notebook: ``main(**SMALL)`` runs two cheap cases.
"""

# %% [markdown]
# ## Parameters
# Which cases, where the runs go and where the table is written.

# %%
import argparse
import json
import sys
import tempfile
from pathlib import Path

from fem_flag.studies import literate
from fem_flag.studies.extreme_cases import CASES, run_case
from fem_flag.studies.extremes import Workspace

cases = None  # case names (fem_flag.studies.extreme_cases); None: all of them
out = Path(__file__).resolve().parent / "results"  # extremes.json and extremes.md go here
workdir = None  # run directories and the mesh cache; None: a temporary directory
keep = False  # keep the rows of out/extremes.json of the cases not run now
full = True  # every case: the table of the README

PARAMETERS = ("cases", "out", "workdir", "keep", "full")
SMALL = {"cases": ["b=3", "Gd=3"], "out": None, "full": False}


def settings(**overrides):
    """The Parameters above with ``overrides`` applied (an unknown name is an error)."""
    return literate.settings(globals(), PARAMETERS, overrides)


# %% [markdown]
# ## Run the cases
# Each case runs `fem-flag run` / `fem-flag rheology` in a subprocess from the repository root and
# checks the exit status, the files and the physics (fem_flag/studies/extremes.py: the contract).


# %%
def run_all(p) -> list[dict]:
    names = list(CASES) if p.cases is None else list(p.cases)
    unknown = [n for n in names if n not in CASES]
    if unknown:
        raise SystemExit(f"unknown cases {unknown}; known: {', '.join(CASES)}")
    with tempfile.TemporaryDirectory() as tmp:
        ws = Workspace(Path(p.workdir or tmp), python=sys.executable)
        rows = []
        for name in names:
            print(f"--- {name}", flush=True)
            row = run_case(name, ws).to_dict()
            row["case"] = name
            print(f"    {'ok' if row['ok'] else 'FAILED'} ({row['seconds']} s): {row['measured']}", flush=True)
            rows.append(row)
    return rows


# %% [markdown]
# ## The table

# %%
def table(rows: list[dict]) -> str:
    head = "| extreme | scene and settings | outcome | measured | check (limit, tolerance) | ok | s |\n|---|---|---|---|---|---|---|\n"
    lines = []

    def cell(text: str) -> str:  # a '|' inside a cell (|Q|², |Δ|) would end it
        return text.replace("|", "\\|")

    for r in rows:
        measured = r["measured"] + (f" ({r['note']})" if r["note"] else "")
        ok = "yes" if r["ok"] else "**no**" + "".join(f": {p}" for p in r["problems"])
        cells = [r["extreme"], r["setting"], r["outcome"], measured, r["limit"], ok, f"{r['seconds']:.0f}"]
        lines.append("| " + " | ".join(cell(c) for c in cells) + " |")
    return head + "\n".join(lines) + "\n"


# %% [markdown]
# ## Checks
# Every case kept the contract and met its check.

# %%
def main(**overrides) -> dict:
    p = settings(**overrides)
    rows = run_all(p)
    old = Path(p.out) / "extremes.json" if p.out is not None else None
    if p.keep and old is not None and old.exists():
        new = {r["case"]: r for r in rows}
        kept = {r["case"]: r for r in json.loads(old.read_text()) if r["case"] in CASES}
        rows = [new.get(n, kept.get(n)) for n in CASES if n in new or n in kept]
    md = table(rows)
    if p.out is not None:
        Path(p.out).mkdir(parents=True, exist_ok=True)
        (Path(p.out) / "extremes.json").write_text(json.dumps(rows, indent=1, allow_nan=False) + "\n")
        (Path(p.out) / "extremes.md").write_text(md)
    print(md)
    failed = [r["case"] for r in rows if not r["ok"]]
    assert not failed, f"cases that failed: {failed}"
    return {"rows": rows, "table": md}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=None, help="case names (default: all)")
    ap.add_argument("--workdir", default=None, help="keep the runs here (default: a temporary directory)")
    ap.add_argument("--keep", action="store_true", help="keep the other cases' rows of extremes.json")
    a = ap.parse_args()
    main(cases=a.cases, workdir=a.workdir, keep=a.keep)
