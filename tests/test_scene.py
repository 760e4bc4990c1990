"""Scene validation: every bad input gives one line naming the key, before any work."""

import subprocess
import sys

import pytest

from fem_flag.scene import LATER_KEYS, SceneError, embedded_scenes, load_scene, scene_from_dict

HELIX = {"kind": "helix"}
SPHEROID = {"kind": "spheroid"}

BAD = [
    ({"geometry": {**HELIX, "radius": 1}}, "unknown key 'geometry.radius'"),
    ({"geometry": HELIX, "flow": {"solvr": "direct"}}, "unknown key 'flow.solvr'"),
    ({"geometry": HELIX, "extras": {}}, "unknown key 'extras'"),
    ({"geometry": {**HELIX, "lateral_size": "big"}}, "geometry.lateral_size"),
    ({"geometry": {**HELIX, "filament_radius": 0.0}}, "geometry.filament_radius"),
    ({"geometry": {**HELIX, "filament_radius": -0.1}}, "geometry.filament_radius"),
    ({"geometry": {**HELIX, "filament_radius": 0.8}}, "below the helix radius"),
    ({"geometry": {**HELIX, "pitch_angle": 0.0}}, "geometry.pitch_angle"),
    ({"geometry": {**HELIX, "pitch_angle": 0.5}}, "geometry.pitch_angle"),
    ({"geometry": {**HELIX, "lateral_size": 1.0}}, "body not inside the box"),
    ({"geometry": {**SPHEROID, "box": [1.5, 10, 10]}}, "body not inside the box"),
    ({"geometry": {**SPHEROID, "box": [4, 0.5, 10]}}, "body not inside the box"),
    ({"geometry": {**SPHEROID, "semi_axes": [0.3, 1.0]}}, "geometry.semi_axes"),
    ({"geometry": {**SPHEROID, "outer": "sphere"}}, "geometry.outer"),
    ({"geometry": {**SPHEROID, "motion": "tumble"}}, "geometry.motion"),
    ({"geometry": {"kind": "cube"}}, "geometry.kind"),
    ({"geometry": HELIX, "mesh": {"h_body": 0.0}}, "mesh.h_body"),
    ({"geometry": HELIX, "mesh": {"h_far": -1.0}}, "mesh.h_far"),
    ({"geometry": HELIX, "mesh": {"h_body": 0.5}}, "smaller than the body thickness"),
    ({"geometry": HELIX, "mesh": {"h_body": 0.05, "h_far": 0.01}}, "mesh.h_far"),
    ({"geometry": HELIX, "flow": {"solver": "lu"}}, "flow.solver"),
    ({"geometry": HELIX, "flow": {"penalty": 0.0}}, "flow.penalty"),
    ({"geometry": HELIX, "flow": {"lateral_boundary": "slip"}}, "flow.lateral_boundary"),
    ({"geometry": HELIX, "flow": {"grad_div": -1.0}}, "flow.grad_div"),
    ({"geometry": HELIX, "flow": {"grad_div": 1.0, "solver": "schur-cg"}}, "schur-cg' cannot take it"),
    ({"geometry": HELIX, "flow": {"grad_div": 1.0}, "polymer": {"model": "oldroyd-b", "De": 1.0, "gamma": 0.05},
      "time": {"dt": 0.02, "t_end": 1.0}},
     "not built for the Oldroyd-B solver"),
    ({"geometry": HELIX, "polymer": {"model": "maxwell"}}, "polymer.model"),
    ({}, "missing key 'geometry'"),
]


@pytest.mark.parametrize("data,needle", BAD, ids=[b[1][:30] for b in BAD])
def test_bad_input_one_line(data, needle):
    with pytest.raises(SceneError) as err:
        scene_from_dict(data)
    msg = str(err.value)
    assert needle in msg
    assert "\n" not in msg


def test_embedded_scenes_load_and_hash_stably():
    names = embedded_scenes()
    assert {"helix-newtonian", "spheroid-rotation", "spheroid-translation", "sheet-oldroyd"} <= set(names)
    for n in names:
        s = load_scene(n)
        assert s.name == n
        assert s.hash() == load_scene(n).hash()
    a = load_scene("helix-newtonian")
    assert a.with_updates(mesh={"h_body": a.mesh.h_body * 0.75}).hash() != a.hash()


def test_later_keys_at_their_defaults_keep_the_hash():
    # Run directories are keyed by Scene.hash: a key added later (flow.grad_div, flow.body,
    # mesh.curved) must not change the hash of a scene that leaves it at its default, and must
    # change it when set.
    a = load_scene("spheroid-rotation")
    assert a.with_updates(flow={"grad_div": 0.0}).hash() == a.hash()
    assert a.with_updates(flow={"grad_div": 3.0}).hash() != a.hash()
    d = a.to_dict()
    assert set(LATER_KEYS) == {("flow", "grad_div"), ("polymer", "log_splitting"), ("flow", "body"),
                               ("mesh", "curved"), ("mesh", "interior_growth")}
    for section, key in LATER_KEYS:
        del d[section][key]  # the dump before the keys existed
    import hashlib
    import json

    assert hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16] == a.hash()


def test_log_splitting_default_is_strang_and_lie_keeps_the_old_hash():
    # polymer.log_splitting came after run directories were keyed, all of them first-order ("lie");
    # the log form's default is now "strang": a log-form scene that does not set the key is the
    # second-order scheme and hashes anew, one that sets "lie" hashes as the scene did before the
    # key existed (its old run directories stay valid); every other scene keeps "lie" and its hash
    import hashlib
    import json

    def old_hash(scene):  # the dump before the later keys existed
        d = scene.to_dict()
        for section, key in LATER_KEYS:
            del d[section][key]
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]

    a = scene_from_dict({"geometry": HELIX, "polymer": {"model": "oldroyd-b", "De": 1.0, "log_conformation": True},
                         "time": {"dt": 0.1, "t_end": 1.0}})
    assert a.polymer.log_splitting == "strang" and "log_splitting" not in a.polymer.model_fields_set
    assert a.with_updates(polymer={"log_splitting": "strang"}).hash() == a.hash()
    lie = a.with_updates(polymer={"log_splitting": "lie"})
    assert lie.polymer.log_splitting == "lie" and lie.hash() == old_hash(lie) != a.hash()
    # switching to the stress form resolves the default again (the key was never set)
    stress = a.with_updates(polymer={"log_conformation": False})
    assert stress.polymer.log_splitting == "lie" and stress.hash() == old_hash(stress)
    dumbbells = scene_from_dict({"geometry": HELIX, "polymer": {"model": "hookean", "De": 1.0, "Gd": 0.5}})
    assert dumbbells.polymer.log_splitting == "lie" and dumbbells.hash() == old_hash(dumbbells)


def test_unknown_scene_name():
    with pytest.raises(SceneError, match="unknown scene"):
        load_scene("no-such-scene")


def test_cli_user_error_has_no_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[geometry]\nkind = "helix"\nfilament_radius = 2.0\n')
    r = subprocess.run([sys.executable, "-m", "fem_flag.cli", "run", str(bad)], capture_output=True, text=True)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "geometry.filament_radius" in lines[0]
    # nothing was written for the failed run
    assert not (tmp_path / "results").exists()


POLY_BAD = [
    ({"geometry": HELIX, "polymer": {"model": "hookean", "Gd": 0.5}}, "polymer.De is required"),
    ({"geometry": HELIX, "polymer": {"model": "hookean", "De": 1.0}}, "polymer.Gd is required"),
    ({"geometry": HELIX, "polymer": {"model": "fene", "De": 1.0, "Gd": 0.5}}, "polymer.b"),
    ({"geometry": HELIX, "polymer": {"model": "fene", "De": 1.0, "Gd": 0.5, "b": 2.0}}, "polymer.b"),
    ({"geometry": HELIX, "polymer": {"model": "hookean", "De": 1.0, "Gd": 0.5, "b": 40.0}}, "polymer.b"),
    ({"geometry": HELIX, "polymer": {"model": "hookean", "De": -1.0, "Gd": 0.5}}, "polymer.De"),
    ({"geometry": HELIX, "polymer": {"model": "hookean", "De": 1.0, "Gd": 0.5, "gamma": -0.1}}, "polymer.gamma"),
    ({"geometry": HELIX, "polymer": {"model": "hookean", "De": 1.0, "Gd": 0.5, "dumbbells": 0}}, "polymer.dumbbells"),
    ({"geometry": HELIX, "polymer": {"De": 1.0}}, "polymer.model = 'none'"),
    ({"geometry": HELIX, "time": {"dt": 0.01}}, "time"),
    ({"geometry": HELIX, "polymer": {"model": "hookean", "De": 1.0, "Gd": 0.5}, "time": {"dt": 0.0}}, "time.dt"),
    ({"geometry": {**SPHEROID, "motion": "translation", "box": [12, 5, 5]},
      "polymer": {"model": "hookean", "De": 1.0, "Gd": 0.5}}, "'no-slip' walls"),
    ({"geometry": {**SPHEROID, "motion": "translation", "box": [12, 5, 5]}, "flow": {"lateral_boundary": "no-slip"},
      "polymer": {"model": "hookean", "De": 1.0, "Gd": 0.5, "region_radius": 2.0}}, "polymer.region_radius"),
    ({"geometry": {**SPHEROID, "outer": "tube"}, "polymer": {"model": "hookean", "De": 1.0, "Gd": 0.5}}, "outer = 'box'"),
    ({"geometry": HELIX, "flow": {"lateral_boundary": "no-slip"}, "polymer": {"model": "hookean", "De": 1.0, "Gd": 0.5}},
     "zero-gradient"),
    ({"geometry": HELIX, "polymer": {"model": "hookean", "De": 1.0, "Gd": 0.5, "region_radius": 9.0}}, "region_radius"),
    ({"geometry": HELIX, "polymer": {"model": "oldroyd-b"}}, "polymer.De is required"),
    ({"geometry": HELIX, "polymer": {"model": "oldroyd-b", "De": 1.0, "Gd": 0.5}}, "polymer.Gd: not a parameter"),
    ({"geometry": HELIX, "polymer": {"model": "oldroyd-b", "De": 1.0}}, "needs [time]"),
    ({"geometry": {**SPHEROID, "motion": "translation", "box": [12, 5, 5]}, "flow": {"lateral_boundary": "no-slip"},
      "polymer": {"model": "oldroyd-b", "De": 1.0}, "time": {"dt": 0.1, "t_end": 1.0}}, "motion = 'rotation'"),
    ({"geometry": HELIX, "polymer": {"model": "hookean", "De": 1.0, "Gd": 0.5, "log_conformation": True}},
     "oldroyd-b' only"),
    ({"geometry": HELIX, "polymer": {"model": "hookean", "De": 1.0, "Gd": 0.5, "log_splitting": "strang"}},
     "polymer.log_splitting applies to model = 'oldroyd-b' only"),
    ({"geometry": HELIX, "polymer": {"model": "auto", "De": 1.0, "log_splitting": "strang"}},
     "polymer.log_splitting applies to model = 'oldroyd-b' only"),
    ({"geometry": HELIX, "polymer": {"model": "oldroyd-b", "De": 1.0, "log_conformation": True,
                                     "log_splitting": "marchuk"}, "time": {"dt": 0.1, "t_end": 1.0}},
     "polymer.log_splitting = 'marchuk': input should be 'lie' or 'strang'"),
    ({"geometry": HELIX, "polymer": {"model": "oldroyd-b", "De": 1.0, "log_splitting": "strang"},
      "time": {"dt": 0.1, "t_end": 1.0}}, "needs polymer.log_conformation = true"),
    ({"geometry": {"kind": "sheet"}, "polymer": {"model": "hookean", "De": 1.0, "Gd": 0.5}}, "needs [time]"),
    ({"geometry": {"kind": "sheet"}, "flow": {"lateral_boundary": "no-slip"}}, "only flow.penalty"),
    ({"geometry": {"kind": "sheet", "half_height": 0.5}}, "geometry.half_height"),
    ({"geometry": {"kind": "sheet", "amplitude": -0.1}}, "geometry.amplitude"),
    ({"geometry": {"kind": "sheet"}, "mesh": {"h_body": 0.1}}, "mesh.h_body"),
    ({"geometry": {"kind": "sheet"}, "polymer": {"model": "oldroyd-b", "De": 1.0}}, "needs [time]"),
]


@pytest.mark.parametrize("data,needle", POLY_BAD, ids=[b[1][:30] for b in POLY_BAD])
def test_bad_polymer_input_one_line(data, needle):
    with pytest.raises(SceneError) as err:
        scene_from_dict(data)
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_with_updates_keeps_defaults_unset():
    s = scene_from_dict({"geometry": HELIX, "polymer": {"model": "hookean", "De": 1.0, "Gd": 0.5}, "time": {"t_end": 2.0}})
    t = s.with_updates(time={"dt": 0.02})
    assert t.time.dt == 0.02 and t.time.t_end == 2.0 and t.polymer.De == 1.0
    assert load_scene("helix-newtonian").with_updates(mesh={"h_body": 0.03}).mesh.h_body == 0.03
