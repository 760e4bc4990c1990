"""The Parameters cell of the literate study scripts (``studies/*.py``): one way to override it;
the sibling-script loader and the figure scripts' command line."""

from __future__ import annotations

import argparse
import importlib.util
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from types import ModuleType, SimpleNamespace


def settings(values: Mapping, names: Iterable[str], overrides: Mapping) -> SimpleNamespace:
    """The parameters ``names`` read from ``values`` (a script's globals), with ``overrides``
    applied; an override that is not a parameter is an error (``TypeError`` naming it)."""
    names = list(names)
    unknown = set(overrides) - set(names)
    if unknown:
        raise TypeError(f"unknown parameters: {sorted(unknown)}")
    return SimpleNamespace(**{**{k: values[k] for k in names}, **overrides})


def sibling(script: str | Path, name: str) -> ModuleType:
    """The study script ``name``.py beside ``script`` (a script's ``__file__``), imported from its file:
    ``studies/`` is not a package, and the figure scripts share their readers and helpers so."""
    path = Path(script).resolve().parent / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"study_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def figure_cli(main: Callable[..., object], doc: str, argv: list[str] | None = None) -> object:
    """The command line of a figure script: ``--runs DIR`` (the sweeps' directories, default
    ``results``) runs what is missing then reports; ``--report`` builds the tables, figures and
    checks from the points on disk and runs nothing."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--runs", default="results", help="directory of the sweeps' directories")
    ap.add_argument("--report", action="store_true", help="tables, figures and checks from disk; run nothing")
    a = ap.parse_args(argv)
    return main(runs=Path(a.runs), report_only=a.report)


def checked(table: dict, check: Callable[[dict], dict], path: str | Path, **extra) -> dict:
    """Write ``table`` (with ``extra``, e.g. the figure's name) to the JSON file ``path``, then run
    ``check(table)`` and write it again with the checks' results: the table is on disk also when a
    physics check fails (``"checks": "not passed"``, and the AssertionError propagates)."""
    from fem_flag.io.results import write_json

    write_json({**table, **extra, "checks": "not passed"}, path)
    checks = check(table)
    write_json({**table, **checks, **extra, "checks": "passed"}, path)
    return {**table, **checks}
