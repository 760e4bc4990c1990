"""Test configuration shared by every test module.

Pictures are drawn off-screen whatever the machine: matplotlib with the Agg backend, pyvista
with ``pyvista.OFF_SCREEN`` and, without a display, VTK's EGL window (no X server needed), so
the image tests run the same in CI as at a desk.  ``--regenerate-images`` rewrites the
baseline images of ``tests/images/`` from the run instead of comparing with them
(:mod:`tests.test_outputs`).
"""

from __future__ import annotations

import os


def pytest_addoption(parser):
    parser.addoption("--regenerate-images", action="store_true", default=False,
                     help="rewrite the baseline images in tests/images/ instead of comparing with them")


def pytest_configure(config):
    os.environ.setdefault("MPLBACKEND", "Agg")
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import pyvista

    pyvista.OFF_SCREEN = True
