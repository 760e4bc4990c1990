"""The extremes suite: every scene parameter at the ends of its range, each case ending in a check.

A case runs the command line in a subprocess (``fem-flag run SCENE --out DIR --set ...`` or
``fem-flag rheology ...``), so what is checked is what a user gets: the exit status, the files and
what is in them.  Every case must end in one of three ways (the *contract*, :func:`contract`):

* exit 0, a ``results.json`` that is strict JSON (no NaN or Infinity) with finite observables, and
  the case's **physics check** against a known limit (the Newtonian limit, 1 + γ, the exact
  spheroid torque, slender-body/resistive-force theory, the Hookean limit of FENE, the exact
  stationary state of the homogeneous dumbbell chain, Hill–Power monotonicity, ...);
* exit 3 (a named numerical stop) with a strict-JSON ``breakdown.json`` giving the reason;
* exit 2 (refused) with one stderr line ``fem-flag: error: ...`` naming the key;

never a traceback (exit 1), a hang (the case's timeout) or a non-finite number in a file.
Where a limit is reachable but inaccurate (an under-resolved thin body, the penalty at ε = 1e-10)
the case measures the error and says so in its row.

The cases live in :mod:`fem_flag.studies.extreme_cases` (registered with its ``case``;
its ``run_case`` returns a :class:`Row`, the table line); ``studies/extremes.py`` runs them all and
writes the table, ``tests/test_extremes.py`` runs each (the heavy ones marked slow).  Every tolerance states why it is that size.  Scenes are the coarse
helix of the regression cases (r_f 0.2, box 6, h_body 0.1), small spheroids and the 2-D sheet.
"""

from __future__ import annotations

import json
import logging
import math
import os
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

logger = logging.getLogger(__name__)

__all__ = ["Outcome", "Row", "Workspace", "contract", "strict_json"]

#: The coarse helix (tests/regression/cases.py), no pictures.
HELIX = {"geometry": {"kind": "helix", "filament_radius": 0.2, "lateral_size": 6.0},
         "mesh": {"h_body": 0.1, "h_far": 1.0}, "output": {"vtu": False, "png": False}}
SPHEROID = {"geometry": {"kind": "spheroid", "semi_axes": [1.0, 0.35], "box": [4.0, 6.0, 6.0], "motion": "rotation"},
            "mesh": {"h_body": 0.15, "h_far": 1.2}, "output": {"vtu": False, "png": False}}
SHEET = {"geometry": {"kind": "sheet", "amplitude": 0.1}, "mesh": {"h_body": 0.04, "h_far": 0.4, "growth": 0.3},
         "output": {"vtu": False, "png": False}}
#: Short dumbbell runs on the coarse helix (5 steps).
BD = ['polymer.model="hookean"', "polymer.De=1.0", "polymer.Gd=0.55", "polymer.dumbbells=200",
      "polymer.seed=1", "time.dt=0.02", "time.t_end=0.1"]
#: Short Oldroyd-B runs (stress form) on the coarse helix (5 steps).
OB = ['polymer.model="oldroyd-b"', "polymer.gamma=0.05", "time.dt=0.05", "time.t_end=0.25"]
PHI = 0.27 * math.pi


# ---------------------------------------------------------------------------------------------
# running and the contract


def strict_json(path: Path) -> dict:
    """Read ``path`` as strict JSON: NaN, Infinity and -Infinity are refused (``ValueError``)."""
    def refuse(token):
        raise ValueError(f"{path.name}: non-finite number {token}")
    return json.loads(Path(path).read_text(), parse_constant=refuse)


@dataclass
class Outcome:
    """What one command did: exit status (``None``: killed at the timeout), stderr lines, the
    output files, results.json / breakdown.json / the rheology report (parsed strictly)."""

    rc: int | None
    stderr: list[str]
    seconds: float
    files: list[str] = field(default_factory=list)
    results: dict | None = None
    breakdown: dict | None = None
    report: dict | None = None
    problems: list[str] = field(default_factory=list)

    def obs(self, key: str) -> float:
        return float(self.results["observables"][key])


def _finite_numbers(data, where="") -> list[str]:
    """Dotted keys of non-finite floats in parsed JSON (strict parsing already refuses NaN)."""
    if isinstance(data, dict):
        return [k for key, v in data.items() for k in _finite_numbers(v, f"{where}.{key}")]
    if isinstance(data, list):
        return [k for v in data for k in _finite_numbers(v, where)]
    return [where] if isinstance(data, float) and not math.isfinite(data) else []


def contract(o: Outcome, refused_key: str | None = None) -> list[str]:
    """The ways ``o`` breaks the suite's contract (module doc); empty when it keeps it.

    ``refused_key``: the case expects a refusal naming this key (exit 2)."""
    bad = []
    text = "\n".join(o.stderr)
    if o.rc is None:
        return ["hang: killed at the timeout"]
    if "Traceback" in text or o.rc not in (0, 2, 3):
        bad.append(f"exit {o.rc} with a traceback: {o.stderr[-1] if o.stderr else ''}")
    if refused_key is not None and o.rc != 2:
        bad.append(f"expected a refusal naming {refused_key} (exit 2), got exit {o.rc}")
    if o.rc == 2:
        errors = [ln for ln in o.stderr if ln.startswith("fem-flag: error:")]
        if len(errors) != 1 or (refused_key is not None and refused_key not in errors[0]):
            bad.append(f"refusal is not one line naming {refused_key}: {errors}")
    if o.rc == 3 and (o.breakdown is None or not o.breakdown.get("reason")):
        bad.append("exit 3 without a breakdown.json giving the reason")
    if o.rc == 0 and o.results is None and o.report is None:
        bad.append("exit 0 without results")
    return bad + o.problems


class Workspace:
    """Runs commands for the cases: ``root`` holds one directory per run and the mesh cache.

    ``python`` is the interpreter; the command runs with ``cwd`` (the repository root, so that its
    ``fem_flag`` is the one imported) and ``FEM_FLAG_MESH_DIR`` pointing at ``root/meshes``."""

    CODE = "import sys; from fem_flag.cli import main; sys.exit(main())"

    def __init__(self, root: Path, python: str = sys.executable, cwd: Path | None = None, timeout: float = 1800):
        self.root = Path(root)
        self.python, self.timeout = python, timeout
        self.cwd = Path(cwd) if cwd else Path(__file__).resolve().parents[2]
        (self.root / "meshes").mkdir(parents=True, exist_ok=True)
        self.env = dict(os.environ, FEM_FLAG_MESH_DIR=str(self.root / "meshes"))

    def _command(self, args: list[str], timeout: float | None) -> tuple[int | None, list[str], float]:
        t0 = time.perf_counter()
        try:
            done = subprocess.run([self.python, "-c", self.CODE, *args], check=False, capture_output=True, text=True,
                                  cwd=self.cwd, env=self.env, timeout=timeout or self.timeout)
            rc, err, out = done.returncode, done.stderr, done.stdout
        except subprocess.TimeoutExpired as exc:
            rc, err, out = None, (exc.stderr or b"").decode(errors="replace") if isinstance(exc.stderr, bytes) \
                else (exc.stderr or ""), ""
        self._stdout = out
        lines = [ln for ln in err.splitlines() if ln.strip() and "\r" not in ln]
        return rc, lines, time.perf_counter() - t0

    def run(self, name: str, sets: list[str], base: dict = HELIX, timeout: float | None = None) -> Outcome:
        """``fem-flag run`` of ``base`` (a scene dict, written as TOML) with ``--set`` items."""
        d = self.root / name
        d.mkdir(parents=True, exist_ok=True)
        scene = d / "scene.toml"
        scene.write_text(_toml(base))
        out = d / "out"
        rc, lines, secs = self._command(["run", str(scene), "--out", str(out), "--force",
                                         *[f"--set={s}" for s in sets]], timeout)
        o = Outcome(rc, lines, secs, files=sorted(p.name for p in out.glob("*")) if out.exists() else [])
        for attr, fname in (("results", "results.json"), ("breakdown", "breakdown.json")):
            if (out / fname).exists():
                try:
                    setattr(o, attr, strict_json(out / fname))
                except ValueError as err:
                    o.problems.append(str(err))
        if o.results is not None:
            o.problems += [f"non-finite {k}" for k in _finite_numbers(o.results)]
        return o

    def rheology(self, args: list[str], timeout: float | None = None) -> Outcome:
        """``fem-flag rheology ARGS``; the JSON report it prints, parsed strictly."""
        rc, lines, secs = self._command(["rheology", *args], timeout)
        o = Outcome(rc, lines, secs)
        if rc == 0:
            try:
                o.report = json.loads(self._stdout, parse_constant=lambda t: (_ for _ in ()).throw(ValueError(t)))
            except ValueError as err:
                o.problems.append(f"rheology report is not strict JSON: {err}")
        return o


def _toml(data: dict) -> str:
    lines = []
    for section, values in data.items():
        lines.append(f"[{section}]")
        lines += [f"{k} = {json.dumps(v)}" for k, v in values.items()]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------
# cases


@dataclass
class Row:
    """One line of the extremes table."""

    extreme: str  # the parameter and its value
    setting: str  # the scene and what else was set
    outcome: str  # "check" (exit 0), "stop" (exit 3), "refused" (exit 2), or what broke the contract
    measured: str
    limit: str  # the physics check or the expected stop, and its tolerance
    ok: bool
    seconds: float = 0.0
    note: str = ""
    problems: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)


def _outcome(o: Outcome) -> str:
    return {0: "check", 2: "refused", 3: "stop"}.get(o.rc, f"exit {o.rc}")


def _row(o: Outcome | list[Outcome], extreme: str, setting: str, measured: str, limit: str, ok: bool,
         note: str = "", refused_key: str | None = None) -> Row:
    runs = o if isinstance(o, list) else [o]
    problems = [p for r in runs for p in contract(r, refused_key)]
    return Row(extreme, setting, _outcome(runs[0]), measured, limit, bool(ok), note=note, problems=problems)


def _refusal(ws: Workspace, name: str, extreme: str, sets: list[str], key: str, base: dict = HELIX,
             setting: str = "coarse helix") -> Row:
    o = ws.run(name, sets, base)
    line = next((ln for ln in o.stderr if ln.startswith("fem-flag: error:")), "")
    return _row(o, extreme, setting, line.removeprefix("fem-flag: error: "),
                f"exit 2, one line naming {key}", o.rc == 2, refused_key=key)


def _stop(o: Outcome, extreme: str, setting: str, limit: str, note: str = "") -> Row:
    reason = (o.breakdown or {}).get("reason", "")
    return _row(o, extreme, setting, f"exit {o.rc}: {reason}", limit, o.rc == 3, note=note)

