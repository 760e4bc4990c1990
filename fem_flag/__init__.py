"""fem_flag: finite-element Stokes flow of rotating flagella and cell bodies in polymer solutions.

Public API: :func:`load_scene`, :func:`run` (returns a result with ``.observables``; printing it
shows a summary) and :func:`read_results` (a run directory's numbers, series and fields).
"""

__version__ = "0.1.0"

from .scene import Scene, SceneError, load_scene, scene_from_dict


def run(scene, out=None, cache_dir=None):
    """Run a scene (a :class:`Scene`, TOML path or embedded name); see :func:`fem_flag.runner.run`."""
    from .runner import run as _run

    return _run(scene, out=out, cache_dir=cache_dir)


def read_results(path):
    """Read a run's output directory; see :func:`fem_flag.io.reader.read_results`."""
    from .io.reader import read_results as _read

    return _read(path)


__all__ = ["Scene", "SceneError", "load_scene", "scene_from_dict", "run", "read_results", "__version__"]
