"""fem_flag: finite-element Stokes flow of rotating flagella and cell bodies in polymer solutions.

Public API: :func:`load_scene`, :func:`run` (returns a result with ``.observables``).
"""

__version__ = "0.1.0"

from .scene import Scene, SceneError, load_scene, scene_from_dict


def run(scene, out=None, cache_dir=None):
    """Run a scene (a :class:`Scene`, TOML path or embedded name); see :func:`fem_flag.runner.run`."""
    from .runner import run as _run

    return _run(scene, out=out, cache_dir=cache_dir)


__all__ = ["Scene", "SceneError", "load_scene", "scene_from_dict", "run", "__version__"]
