"""Mesh generators (gmsh/OpenCASCADE) for the flagellum and cell-body scenes, and the 2-D sheet.

Public API
----------
helix_mesh, helix_volume
    One pitch of a helical filament in an x-periodic box.
spheroid_mesh, spheroid_volume
    A spheroid in a box or a coaxial tube, optionally x-periodic.
sheet_mesh
    One wavelength of a swimming sheet between walls (2-D, mapped structured
    triangles, not gmsh: the sheet's surfaces are mesh lines).
BodyMesh
    Result object (skfem mesh with named subdomains/boundaries, period,
    cache path, stats, bounds).
periodic_node_pairs
    Node matching of the two x faces of a periodic mesh.
load_msh, default_cache_dir, tet_volumes
    Helpers.

Modules, one job each: :mod:`.helix`, :mod:`.spheroid`, :mod:`.sheet` and
:mod:`.channel` (the 2-D cylinder channel, ``cylinder_channel_mesh``) build
meshes; :mod:`.base` holds :class:`BodyMesh` and the input checks,
:mod:`.gmsh_tools` the gmsh steps the 3-D builders share, :mod:`.cache` the
hash-keyed mesh cache (see :func:`default_cache_dir`), :mod:`.loaders` the
``.msh`` readers and the measures of a loaded mesh, :mod:`.surface` the body as a
boundary (the fluid-only mesh and its curved, isoparametric P2 body surface).
"""

from .base import BodyMesh
from .cache import default_cache_dir
from .loaders import load_msh, periodic_node_pairs, tet_volumes
from .helix import helix_mesh, helix_volume
from .sheet import sheet_mesh
from .spheroid import spheroid_mesh, spheroid_volume

__all__ = [
    "BodyMesh",
    "default_cache_dir",
    "helix_mesh",
    "helix_volume",
    "load_msh",
    "periodic_node_pairs",
    "sheet_mesh",
    "spheroid_mesh",
    "spheroid_volume",
    "tet_volumes",
]
