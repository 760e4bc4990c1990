"""The sweeps behind the reference study's figures (``studies/fig*.py``): run or read them.

A figure script names its sweep files; :func:`sweep_rows` runs each (``fem-flag sweep``, resumable:
only missing points run, killed points resume from their checkpoints) into ``runs/<file stem>/``
and copies its combined table, with a ``reason`` column, to ``out/<file stem>.csv``; without
``full`` it reads the committed tables instead, so the scripts' Table, Figure and Checks cells run
in seconds from the repository alone.  :func:`point_dirs` finds each point's run directory (its
``results.json``, ``structure.h5``) from the sweep's own record.
"""

from __future__ import annotations

import csv
import json
import logging
import re
from pathlib import Path

logger = logging.getLogger(__name__)

__all__ = ["extrapolate_in_inverse_n", "point_dirs", "read_csv", "setting", "sweep_rows", "value", "write_table"]


def read_csv(path: Path) -> list[dict]:
    """A sweep's combined table: numbers as floats, the ``*_reliable`` flags as booleans, empty cells None."""

    def conv(k, v):
        if v == "":
            return None
        if k.endswith("_reliable"):
            return v == "True"
        try:
            return float(v)
        except ValueError:
            return v

    with Path(path).open(newline="") as fh:
        return [{k: conv(k, v) for k, v in row.items()} for row in csv.DictReader(fh)]


def write_table(sweep_dir: Path, path: Path) -> None:
    """The sweep's combined table with a ``reason`` column from its per-run rows (a failed point's
    reason without the checkpoint's path, which names this machine's directories)."""

    def rows(f):
        with f.open(newline="") as fh:
            return list(csv.DictReader(fh))

    runs, combined = rows(sweep_dir / "sweep.csv"), rows(sweep_dir / "sweep_combined.csv")
    axes = [k for k in combined[0] if k.startswith(("polymer.", "geometry.", "mesh.", "time.", "flow."))]
    why = {tuple(r[a] for a in axes): re.sub(r" \(last good checkpoint: [^)]*\)", "", r.get("reason") or "")
           for r in runs}
    with Path(path).open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(combined[0]) + ["reason"])
        w.writeheader()
        for r in combined:
            w.writerow({**r, "reason": why.get(tuple(r[a] for a in axes), "")})


def sweep_rows(sweeps: dict, *, runs: Path, tables: Path, out: Path, full: bool, report_only: bool,
               copy: bool = True) -> dict:
    """Run (or, with ``report_only``, only re-tabulate) every sweep file of ``sweeps`` (name → path)
    into ``runs/<stem>/``, sharing one mesh cache ``runs/meshes``, and copy its table to
    ``out/<stem>.csv`` (with ``copy`` False the table stays in the sweep's directory); with ``full``
    False nothing runs and the rows are ``tables/<stem>.csv``'s.  Returns the rows by name."""
    rows = {}
    for name, path in sweeps.items():
        path = Path(path)
        table_csv = Path(tables) / f"{path.stem}.csv"
        if full:
            from fem_flag.cli import main as cli

            d = Path(runs) / path.stem
            code = cli(["sweep", str(path), "--out", str(d), "--meshes", str(Path(runs) / "meshes")]
                       + (["--report"] if report_only else []))
            if code not in (0, 3):  # 3: some point failed (recorded); the figure marks what is missing
                raise SystemExit(f"fem-flag sweep {path.name} exited {code}")
            table_csv = (Path(out) if copy else d) / f"{path.stem}.csv"
            table_csv.parent.mkdir(parents=True, exist_ok=True)
            write_table(d, table_csv)
        rows[name] = read_csv(table_csv)
    return rows


def value(row: dict, name: str) -> tuple[float, float, bool]:
    """(value, standard error, reliable) of an observable in a combined sweep row (NaN if missing)."""
    nan = float("nan")
    v, se, ok = row.get(name), row.get(f"{name}_se"), row.get(f"{name}_reliable")
    return (nan if v is None else float(v), nan if se is None else float(se), True if ok is None else bool(ok))


def point_dirs(sweep_dir: Path) -> list[tuple[dict, Path]]:
    """(axis values, run directory) of each point of the sweep in ``sweep_dir``, from its sweep.json
    (none if the sweep has not run)."""
    sweep_dir = Path(sweep_dir)
    if not (sweep_dir / "sweep.json").exists():
        return []
    rec = json.loads((sweep_dir / "sweep.json").read_text())
    return [(p["values"], sweep_dir / "points" / p["scene_hash"]) for p in rec["points"]]


def setting(row: dict, sweep_file: Path, key: str):
    """``key`` (e.g. "polymer.De") of a sweep row: its axis value, else the sweep file's ``[set]``
    value, else None (the scene's default)."""
    if key in row:
        return row[key]
    import tomllib

    return tomllib.loads(Path(sweep_file).read_text()).get("set", {}).get(key)


def extrapolate_in_inverse_n(ensembles: list[tuple[int, float, float]]) -> dict | None:
    """An observable of coupled dumbbells at N → ∞ from runs with different ensemble sizes.

    Parameters
    ----------
    ensembles : (N, value, standard error) of each finished run; runs with no finite positive error
        are ignored.

    Returns
    -------
    dict or None
        ``value`` and ``se`` of the intercept of the weighted least-squares line in 1/N (a bias of the
        mean from the flow's fluctuations is O(1/N)), its ``slope``, and ``chi2`` on ``dof`` = (runs − 2)
        degrees of freedom, which test the 1/N law when three or more sizes ran; None with fewer than
        two ensemble sizes.
    """
    import numpy as np

    runs = [(n, v, s) for n, v, s in ensembles if np.isfinite(s) and s > 0]
    if len({n for n, _, _ in runs}) < 2:
        return None
    x, y, s = (np.array(c, dtype=float) for c in zip(*runs))
    x = 1.0 / x
    a = np.column_stack([np.ones_like(x), x]) / s[:, None]
    coef, *_ = np.linalg.lstsq(a, y / s, rcond=None)
    cov = np.linalg.inv(a.T @ a)
    chi2 = float(np.sum(((y - coef[0] - coef[1] * x) / s) ** 2))
    return {"value": float(coef[0]), "se": float(np.sqrt(cov[0, 0])), "slope": float(coef[1]),
            "chi2": chi2, "dof": len(runs) - 2, "N": sorted(int(n) for n, _, _ in runs)}
