"""The tables and the plot of a sweep, rebuilt from what is on disk (``fem-flag sweep --report``).

``sweep.csv`` / the ``rows`` of ``sweep.json``: one row per point and repeat — a column per axis
(its dotted key), ``repeat``, ``scene_hash``, ``status`` (done, failed, interrupted, pending),
``reason``, ``wall_seconds`` (s), then every scalar observable of results.json ``X`` with
``X_se`` (its standard error; empty where none is estimated, e.g. a deterministic Newtonian
solve) and ``X_reliable`` (false where the run lists ``X`` among its ``unreliable_errors``).
``sweep_combined.csv`` / ``combined``: the repeats of a point combined — ``n`` finished repeats,
the mean of ``X`` and ``X_se``: the standard error of the mean across repeats when n ≥ 2, the
single run's otherwise.  ``sweep.png``: each observable against the first axis.  Every finished
unsteady point also gets its ``series.png`` (:func:`fem_flag.figures.series_picture`, from its
results.json) if its run did not draw one (e.g. ``output.png = false``).
"""

from __future__ import annotations

import csv
import datetime as _dt
import json
import logging
import math
from pathlib import Path

from .execute import package_version, point_state
from .spec import Sweep

logger = logging.getLogger(__name__)

__all__ = ["collect_rows", "combine_repeats", "scalar_observables", "write_report"]

#: Status of a point directory as reported in the tables.
STATUS = {"done": "done", "failed": "failed", "interrupted": "interrupted", "todo": "pending"}


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _flatten(obs: dict, where: str = "") -> dict:
    out = {}
    for k, v in obs.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{where}{k}."))
        else:
            out[f"{where}{k}"] = v
    return out


def scalar_observables(obs: dict) -> dict:
    """Scalar observables of a results.json ``observables`` table.

    Returns
    -------
    dict
        name (dotted for nested tables) -> (value, standard error or None, reliable); numbers
        only (lists, strings and flags are left out), ``X_se`` entries folded into ``X``.
    """
    flat = _flatten(obs)
    unreliable = set(obs.get("unreliable_errors") or [])
    out = {}
    for name, v in flat.items():
        if name.endswith("_se") or not (_is_number(v) or (v is None and f"{name}_se" in flat)):
            continue
        se = flat.get(f"{name}_se")
        out[name] = (v, se if _is_number(se) else None, name not in unreliable)
    return out


def _read(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def collect_rows(sweep: Sweep, out: str | Path) -> tuple[list[dict], list[str]]:
    """One row per point and repeat from ``out/points`` (point.json, results.json).

    Returns
    -------
    rows : list of dict (columns of the module doc)
    observables : the observable names in order of first appearance
    """
    points_dir, version = Path(out) / "points", package_version()
    rows, names = [], []
    for p in sweep.points:
        d = points_dir / p.hash
        state = point_state(d, p.hash, version)
        rec = _read(d / "point.json") or {}
        row = {**p.values, "repeat": p.repeat, "scene_hash": p.hash, "status": STATUS[state],
               "reason": rec.get("reason") if state != "todo" else None, "wall_seconds": rec.get("wall_seconds")}
        if state == "done":
            res = _read(d / "results.json") or {}
            if row["wall_seconds"] is None:
                row["wall_seconds"] = res.get("timings", {}).get("total")
            for name, (v, se, ok) in scalar_observables(res.get("observables", {})).items():
                if name not in names:
                    names.append(name)
                row.update({name: v, f"{name}_se": se, f"{name}_reliable": ok})
        rows.append(row)
    for row in rows:
        for name in names:
            for col in (name, f"{name}_se", f"{name}_reliable"):
                row.setdefault(col, None)
    return rows, names


def combine_repeats(sweep: Sweep, rows: list[dict], names: list[str]) -> list[dict]:
    """The repeats of each point combined into mean ± standard error (module doc)."""
    groups: dict[int, list[dict]] = {}
    for p, row in zip(sweep.points, rows):
        groups.setdefault(p.index, []).append(row)
    out = []
    for members in groups.values():
        done = [r for r in members if r["status"] == "done"]
        row = {k: members[0][k] for k in sweep.axes}
        row.update(n=len(done), status="done" if len(done) == len(members) else f"{len(done)}/{len(members)} done",
                   wall_seconds=sum(r["wall_seconds"] or 0.0 for r in members))
        for name in names:
            vals = [r[name] for r in done if _is_number(r[name])]
            mean = sum(vals) / len(vals) if vals else None
            if len(vals) >= 2:
                var = sum((v - mean) ** 2 for v in vals) / (len(vals) - 1)
                se = math.sqrt(var / len(vals))
            else:
                se = next((r[f"{name}_se"] for r in done if _is_number(r[name])), None)
            ok = all(r[f"{name}_reliable"] for r in done if _is_number(r[name])) if vals else None
            row.update({name: mean, f"{name}_se": se, f"{name}_reliable": ok})
        out.append(row)
    return out


def _write_csv(rows: list[dict], path: Path) -> Path:
    cols = list(rows[0]) if rows else []
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for r in rows:
            w.writerow(["" if r[c] is None else r[c] for c in cols])
    tmp.replace(path)
    return path


def _plot(sweep: Sweep, combined: list[dict], names: list[str], path: Path) -> Path | None:
    """sweep.png: each observable against the first axis, one line per value of the others."""
    from ..viz.plots import sweep_png

    axes = list(sweep.axes)
    first, others = (axes[0], axes[1:]) if axes else (None, [])
    panels: dict = {}
    for name in names:
        lines: dict = {}
        for i, row in enumerate(combined):
            if not _is_number(row[name]):
                continue
            label = ", ".join(f"{k} = {row[k]}" for k in others)
            x = row[first] if first else i
            lines.setdefault(label, ([], [], []))
            for lst, v in zip(lines[label], (x, row[name], row[f"{name}_se"])):
                lst.append(v)
        if lines:
            panels[name] = [(label, x, y, [e if _is_number(e) else 0.0 for e in err])
                            for label, (x, y, err) in lines.items()]
    if not panels:
        return None
    return sweep_png(first or "point", panels, path, title=f"sweep of {sweep.scene} ({len(sweep.points)} runs)")


def _point_series(sweep: Sweep, out: Path) -> None:
    """series.png in every finished point directory whose run has a series and drew none."""
    from ..figures import series_picture

    for p in sweep.points:
        d = out / "points" / p.hash
        if (d / "series.png").exists() or not (d / "results.json").exists():
            continue
        res = _read(d / "results.json") or {}
        if not res.get("series"):
            continue
        try:
            series_picture(res["series"], (res.get("polymer") or {}).get("quasi_steady"), d / "series.png",
                           title=f"{sweep.scene} point {p.index}: " + ", ".join(f"{k} = {v}" for k, v in p.values.items()))
        except Exception as err:  # noqa: BLE001 - a plot must never cost the tables
            logger.warning("%s/series.png not written: %s", d, err)


def write_report(sweep: Sweep, out: str | Path, cluster: dict | None = None, invocation: dict | None = None) -> dict:
    """Write sweep.csv, sweep_combined.csv, sweep.json and sweep.png from ``out/points``.

    ``cluster`` and ``invocation`` (the counts of the last run) are recorded in sweep.json; when
    not given (``--report``) those of an earlier sweep.json are kept.

    Returns
    -------
    dict
        File kind -> path.
    """
    from ..io.results import write_json
    from ..provenance import git_revision, package_versions

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    before = _read(out / "sweep.json") or {}
    rows, names = collect_rows(sweep, out)
    combined = combine_repeats(sweep, rows, names)
    counts = {s: sum(r["status"] == s for r in rows) for s in STATUS.values()}
    files = {"csv": _write_csv(rows, out / "sweep.csv"), "combined_csv": _write_csv(combined, out / "sweep_combined.csv")}
    doc = {
        "sweep": sweep.to_dict(),
        "provenance": {"versions": package_versions(), "git_revision": git_revision(),
                       "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")},
        "cluster": cluster if cluster is not None else before.get("cluster"),
        "last_run": invocation if invocation is not None else before.get("last_run"),
        "status": counts,
        "observables": names,
        "points": [{"index": p.index, "repeat": p.repeat, "values": p.values, "scene_hash": p.hash}
                   for p in sweep.points],
        "rows": rows,
        "combined": combined,
    }
    files["json"] = write_json(doc, out / "sweep.json")
    _point_series(sweep, out)
    try:
        png = _plot(sweep, combined, names, out / "sweep.png")
        if png:
            files["png"] = png
    except Exception as err:  # noqa: BLE001 - a plot must never cost the tables
        logger.warning("sweep.png not written: %s", err)
    return files
