"""Where a result came from: package versions, the source revision, the scene hash, the time."""

from __future__ import annotations

import datetime as _dt
import platform
import subprocess
from importlib import metadata
from pathlib import Path

_PACKAGES = ("fem_flag", "numpy", "scipy", "scikit-fem", "gmsh", "meshio", "numba", "pypardiso", "pyamg", "pyvista")


def package_versions() -> dict:
    """Versions of Python and of the packages a result depends on (None where absent)."""
    out = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def git_revision() -> str | None:
    """Revision of the source tree the package runs from ('+dirty' if modified), or None."""
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"], cwd=here, capture_output=True, text=True, timeout=5
        ).stdout.strip()
        return rev + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None


def provenance(scene) -> dict:
    """The provenance block of results.json and breakdown.json."""
    return {
        "versions": package_versions(),
        "git_revision": git_revision(),
        "scene_hash": scene.hash(),
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
