"""Tests of the gmsh mesh builders in :mod:`fem_flag.mesh`.

Volume tolerances use the discretisation estimate for a surface
triangulated with (near-equilateral) triangles of edge ``h`` whose vertices
lie on the exact surface: the mean gap between the flat triangle and the
surface is ``h^2 (k1 + k2) / 16``, so the relative volume deficit is

    est = h^2 / (16 V) * integral (k1 + k2) dA.

For a tube of radius r_f this is exactly ``h^2 / (8 r_f^2)`` (the tube's
mean curvature integrates to ``2 pi * length``), i.e. 3/4 of the
inscribed-polygon deficit ``(2 pi^2 / 3) (h / (2 pi r_f))^2 = h^2/(6 r_f^2)``
of the circular cross-section; the polygon value is used as the upper bound.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from fem_flag.mesh import (
    BodyMesh,
    helix_mesh,
    helix_volume,
    periodic_node_pairs,
    spheroid_mesh,
    spheroid_volume,
    tet_volumes,
)
from fem_flag.mesh.cache import cache_key

COARSE_HELIX = {"pitch_angle": 0.27, "filament_radius": 0.2, "lateral_size": 4.0, "h_body": 0.12, "h_far": 1.0}
COARSE_SPHEROID = {"semi_axes": (1.0, 0.35), "h_body": 0.1, "h_far": 0.8}


def spheroid_deficit_estimate(b: float, a: float, h: float) -> float:
    """Relative volume deficit estimate h^2/(16 V) * int (k1 + k2) dA."""
    t = np.linspace(0.0, math.pi, 20001)[1:-1]
    xp, rp = -b * np.sin(t), a * np.cos(t)
    xpp, rpp = -b * np.cos(t), -a * np.sin(t)
    r = a * np.sin(t)
    sp = np.hypot(xp, rp)
    k_merid = np.abs(xp * rpp - rp * xpp) / sp**3
    k_par = np.abs(xp) / (r * sp)
    integral = np.trapezoid((k_merid + k_par) * 2 * math.pi * r * sp, t)
    return h * h * integral / (16.0 * spheroid_volume((b, a)))


def body_volume(bm: BodyMesh) -> float:
    return float(tet_volumes(bm.mesh, bm.mesh.subdomains["body"]).sum())


def check_interface(bm: BodyMesh) -> None:
    """Every interface facet is shared by exactly one body and one fluid tet."""
    m = bm.mesh
    f = m.boundaries["interface"]
    assert len(f) > 0
    e0, e1 = m.f2t[:, f]
    assert (e0 >= 0).all() and (e1 >= 0).all(), "interface facet on the domain boundary"
    in_body = np.zeros(m.t.shape[1], dtype=bool)
    in_body[m.subdomains["body"]] = True
    assert (in_body[e0] != in_body[e1]).all(), "interface facet not between body and fluid"
    # subdomains partition the mesh
    assert len(m.subdomains["body"]) + len(m.subdomains["fluid"]) == m.t.shape[1]


def check_outer_faces(bm: BodyMesh, names: list[str]) -> None:
    """Outer boundary groups are boundary facets lying on the right planes."""
    m = bm.mesh
    (x0, x1), (y0, y1), (z0, z1) = bm.bounds
    planes = {"xmin": (0, x0), "xmax": (0, x1), "ymin": (1, y0), "ymax": (1, y1), "zmin": (2, z0), "zmax": (2, z1)}
    for name in names:
        f = m.boundaries[name]
        assert len(f) > 0, name
        assert (m.f2t[1, f] == -1).all(), f"{name} contains interior facets"
        if name in planes:
            axis, val = planes[name]
            # 1e-9: the faces are planes meshed by gmsh; nodes sit on them to round-off
            assert np.abs(m.p[axis, m.facets[:, f]] - val).max() < 1e-9, name
    # all nodes are used by tets (gmsh geometry points were dropped)
    assert len(np.unique(m.t)) == m.p.shape[1]


def check_periodic(bm: BodyMesh) -> None:
    m = bm.mesh
    i_min, i_max = periodic_node_pairs(m, bm.period)
    on_xmin = np.unique(m.facets[:, m.boundaries["xmin"]])
    on_xmax = np.unique(m.facets[:, m.boundaries["xmax"]])
    # perfect matching of the full face node sets
    assert np.array_equal(np.sort(i_min), on_xmin)
    assert np.array_equal(np.sort(i_max), on_xmax)
    # 1e-9: slave nodes are snapped onto translated master nodes (round-off only)
    assert np.abs(m.p[1:, i_min] - m.p[1:, i_max]).max() < 1e-9
    assert np.abs(m.p[0, i_max] - m.p[0, i_min] - bm.period).max() < 1e-9


# ---------------------------------------------------------------- helix
@pytest.fixture(scope="module")
def coarse_helix(tmp_path_factory):
    return helix_mesh(**COARSE_HELIX, cache_dir=tmp_path_factory.mktemp("helix"))


def test_helix_groups(coarse_helix):
    bm = coarse_helix
    assert set(bm.mesh.subdomains) == {"fluid", "body"}
    faces = ["xmin", "xmax", "ymin", "ymax", "zmin", "zmax"]
    assert set(bm.mesh.boundaries) == set(faces) | {"interface"}
    check_outer_faces(bm, faces)
    check_interface(bm)
    phi = 0.27 * math.pi
    assert bm.period == pytest.approx(2 * math.pi * math.cos(phi), rel=1e-12)
    assert bm.bounds[1] == (-2.0, 2.0)
    for k in ("cells", "nodes", "body_cells", "min_sicn", "mean_sicn", "mesh_seconds", "cached"):
        assert k in bm.stats
    assert bm.stats["cells"] == bm.mesh.t.shape[1]
    assert bm.stats["min_sicn"] > 0.1  # no slivers: HXT + optimiser gives ~0.3
    assert bm.path.is_file() and bm.path.with_suffix(".json").is_file()


def test_helix_periodic(coarse_helix):
    check_periodic(coarse_helix)


def test_helix_body_volume(coarse_helix, tmp_path):
    rf, h = COARSE_HELIX["filament_radius"], COARSE_HELIX["h_body"]
    exact = helix_volume(0.27, rf)
    assert exact == pytest.approx(2 * math.pi**2 * rf**2)
    deficit = 1.0 - body_volume(coarse_helix) / exact
    polygon = (2 * math.pi**2 / 3) * (h / (2 * math.pi * rf)) ** 2  # inscribed polygon, chord h
    # triangulated tube: expected h^2/(8 r^2) = 0.75*polygon (measured ~0.74); the
    # 1.25 margin covers gmsh edges deviating from h; the lower bound checks that
    # the deficit is really the surface discretisation (body nodes on the surface)
    assert 0.4 * polygon < deficit < 1.25 * polygon
    # refinement: deficit ~ h^2, so h 0.12 -> 0.08 should shrink it by ~0.44
    fine = helix_mesh(**{**COARSE_HELIX, "h_body": 0.08}, cache_dir=tmp_path)
    deficit_fine = 1.0 - body_volume(fine) / exact
    assert 0.0 < deficit_fine < 0.7 * deficit


def test_helix_cache(coarse_helix, tmp_path):
    cache = coarse_helix.path.parent
    t0 = time.perf_counter()
    again = helix_mesh(**COARSE_HELIX, cache_dir=cache)
    dt = time.perf_counter() - t0
    assert again.stats["cached"] is True
    assert coarse_helix.stats["cached"] is False
    assert again.path == coarse_helix.path
    assert again.mesh.p.shape == coarse_helix.mesh.p.shape
    assert again.stats["mesh_seconds"] == coarse_helix.stats["mesh_seconds"]
    # loading a ~10k-cell mesh takes ~0.1 s; 2 s leaves room for a loaded CI box
    assert dt < 2.0
    other = cache_key("helix", 1, {**COARSE_HELIX, "h_far": 1.1})
    assert other != cache_key("helix", 1, COARSE_HELIX)
    assert cache_key("helix", 1, COARSE_HELIX) != cache_key("helix", 2, COARSE_HELIX)
    # rounding to 12 significant digits: float noise does not change the key
    assert cache_key("helix", 1, {**COARSE_HELIX, "h_far": 1.0 + 1e-15}) == cache_key("helix", 1, COARSE_HELIX)
    assert coarse_helix.stats["key"] in coarse_helix.path.name


def test_cache_env_dir(monkeypatch, tmp_path):
    from fem_flag.mesh import default_cache_dir

    monkeypatch.setenv("FEM_FLAG_MESH_DIR", str(tmp_path / "m"))
    assert default_cache_dir() == tmp_path / "m"


@pytest.mark.parametrize(
    "override, name",
    [
        ({"filament_radius": 0.0}, "filament_radius"),
        ({"filament_radius": -0.1}, "filament_radius"),
        ({"filament_radius": 0.9}, "filament_radius"),  # >= R_h = sin(0.27 pi) = 0.75
        ({"h_body": 0.0}, "h_body"),
        ({"h_body": 0.3}, "h_body"),  # > filament_radius
        ({"h_far": 0.05}, "h_far"),  # < h_body
        ({"growth": 0.0}, "growth"),
        ({"lateral_size": 1.5}, "lateral_size"),  # box narrower than the helix
        ({"pitch_angle": 0.5}, "pitch_angle"),
        ({"pitch_angle": 0.0}, "pitch_angle"),
        ({"h_body": float("nan")}, "h_body"),
    ],
)
def test_helix_bad_parameters(override, name, tmp_path):
    with pytest.raises(ValueError, match=f"^{name}"):
        helix_mesh(**{**COARSE_HELIX, **override}, cache_dir=tmp_path)
    assert not list(tmp_path.iterdir())  # nothing written


@pytest.mark.parametrize(
    "override, name",
    [
        ({"semi_axes": (1.0, 0.0)}, r"semi_axes\[1\]"),
        ({"semi_axes": (1.0,)}, "semi_axes"),
        ({"box": (1.5, 3.0, 3.0)}, r"box\[0\]"),  # Lx/2 < b + h_body
        ({"box": (4.0, 0.7, 3.0)}, r"box\[1\]"),
        ({"outer": "sphere"}, "outer"),
        ({"outer": "tube", "box": (4.0, 3.0, 2.0)}, "box"),  # tube needs Ly == Lz
        ({"h_body": 0.5}, "h_body"),  # > a
        ({"periodic": 1}, "periodic"),
    ],
)
def test_spheroid_bad_parameters(override, name, tmp_path):
    kw = dict(COARSE_SPHEROID, box=(4.0, 3.0, 3.0), outer="box", periodic=True)
    with pytest.raises(ValueError, match=f"^{name}"):
        spheroid_mesh(**{**kw, **override}, cache_dir=tmp_path)


# ---------------------------------------------------------------- spheroid
@pytest.mark.parametrize(
    "outer, periodic, box",
    [("box", True, (3.0, 2.4, 2.4)), ("tube", False, (3.0, 2.4, 2.4)), ("tube", True, (3.0, 2.4, 2.4))],
)
def test_spheroid(outer, periodic, box, tmp_path):
    bm = spheroid_mesh(**COARSE_SPHEROID, box=box, outer=outer, periodic=periodic, cache_dir=tmp_path)
    faces = ["xmin", "xmax", "ymin", "ymax", "zmin", "zmax"] if outer == "box" else ["xmin", "xmax", "wall"]
    assert set(bm.mesh.boundaries) == set(faces) | {"interface"}
    assert set(bm.mesh.subdomains) == {"fluid", "body"}
    check_outer_faces(bm, faces)
    check_interface(bm)
    if outer == "tube":
        m = bm.mesh
        r = np.hypot(*m.p[1:, m.facets[:, m.boundaries["wall"]]])
        # linear facets: wall nodes on the cylinder to round-off
        assert np.abs(r - box[1] / 2).max() < 1e-9
    if periodic:
        assert bm.period == pytest.approx(box[0])
        check_periodic(bm)
    else:
        assert bm.period is None
    b, a = COARSE_SPHEROID["semi_axes"]
    est = spheroid_deficit_estimate(b, a, COARSE_SPHEROID["h_body"])
    deficit = 1.0 - body_volume(bm) / spheroid_volume((b, a))
    # measured deficit/est ~ 0.97-1.0 (est ~1.9 %); 0.5..1.3 allows for gmsh
    # edge lengths deviating from h_body near the poles
    assert 0.5 * est < deficit < 1.3 * est


def test_spheroid_volume_refinement(tmp_path):
    kw = {"box": (3.0, 2.4, 2.4), "outer": "box", "periodic": False, "cache_dir": tmp_path}
    exact = spheroid_volume((1.0, 0.35))
    coarse = 1.0 - body_volume(spheroid_mesh((1.0, 0.35), h_body=0.1, h_far=0.8, **kw)) / exact
    fine = 1.0 - body_volume(spheroid_mesh((1.0, 0.35), h_body=0.07, h_far=0.8, **kw)) / exact
    # deficit ~ h^2: expected ratio (0.07/0.1)^2 = 0.49; 0.7 leaves margin
    assert 0.0 < fine < 0.7 * coarse


def test_periodic_node_pairs_rejects_non_periodic():
    from skfem import MeshTet

    m = MeshTet.init_tensor(np.linspace(0, 1, 3), np.linspace(0, 1, 4), np.linspace(0, 1, 4))
    i, _j = periodic_node_pairs(m, 1.0)
    assert len(i) == 16
    p = m.p.copy()
    k = np.flatnonzero(np.isclose(p[0], 1.0))[5]
    p[1, k] += 1e-3
    with pytest.raises(ValueError, match="periodic faces do not match"):
        periodic_node_pairs(MeshTet(p, m.t), 1.0)
    with pytest.raises(ValueError, match="period"):
        periodic_node_pairs(m, 0.9)


# ---------------------------------------------------------------- slow
@pytest.mark.slow
@pytest.mark.parametrize("h_body", [0.05, 0.025])
def test_helix_production(h_body, tmp_path):
    rf = 0.1
    bm = helix_mesh(0.27, rf, 10.0, h_body, 1.5, cache_dir=tmp_path)
    check_periodic(bm)
    check_interface(bm)
    deficit = 1.0 - body_volume(bm) / helix_volume(0.27, rf)
    polygon = h_body**2 / (6 * rf**2)  # = (2 pi^2/3) (h/(2 pi r_f))^2
    assert 0.4 * polygon < deficit < 1.25 * polygon  # see test_helix_body_volume
    assert bm.stats["min_sicn"] > 0.1
    # performance target: well under 20 s on 2 cores (measured ~4 s / ~10 s)
    assert bm.stats["mesh_seconds"] < 40.0


@pytest.mark.slow
@pytest.mark.parametrize("pitch_angle, rf", [(0.15, 0.05), (0.27, 0.3), (0.4, 0.15)])
def test_helix_other_geometries_periodic(pitch_angle, rf, tmp_path):
    bm = helix_mesh(pitch_angle, rf, 6.0, rf / 2, 1.0, cache_dir=tmp_path)
    check_periodic(bm)
    check_interface(bm)
    deficit = 1.0 - body_volume(bm) / helix_volume(pitch_angle, rf)
    assert 0.0 < deficit < 1.25 * (rf / 2) ** 2 / (6 * rf**2)  # see test_helix_body_volume


@pytest.mark.slow
def test_spheroid_production(tmp_path):
    bm = spheroid_mesh((1.0, 0.35), (4.0, 10.0, 10.0), "box", True, 0.07, 1.5, cache_dir=tmp_path)
    check_periodic(bm)
    check_interface(bm)
    est = spheroid_deficit_estimate(1.0, 0.35, 0.07)
    deficit = 1.0 - body_volume(bm) / spheroid_volume((1.0, 0.35))
    assert 0.5 * est < deficit < 1.3 * est  # see test_spheroid
