"""Run a benchmark worker in a fresh process that imports the fem_flag of a given checkout (this
code, or an older revision from ``git worktree add OLD <rev>``), so old and new are timed alike."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path


def run_worker(root: Path, source: str, *args: str) -> dict:
    """Run ``python -c source *args`` in ``root`` with ``PYTHONPATH=root``; the worker prints one
    line ``@@<json>`` (with its ``fem_flag`` path), which is returned parsed.

    Raises
    ------
    RuntimeError
        The worker failed (its stderr's tail), or imported another checkout's fem_flag.
    """
    env = dict(os.environ, PYTHONPATH=str(root))
    done = subprocess.run([sys.executable, "-c", source, *args], cwd=root, capture_output=True, text=True, env=env)
    if done.returncode:
        raise RuntimeError(f"worker in {root} failed:\n{done.stderr[-3000:]}")
    out = json.loads([ln for ln in done.stdout.splitlines() if ln.startswith("@@")][-1][2:])
    if not out["fem_flag"].startswith(str(root)):
        raise RuntimeError(f"worker imported {out['fem_flag']}, not the checkout {root}")
    return out
