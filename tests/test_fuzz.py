"""Fuzzing of scene input: TOML scene files and ``--set`` overrides.

Hypothesis builds scene files from a few valid base scenes (the embedded ones and coarse
variants of each geometry and polymer model), mutates them (valid keys from the schema in
:mod:`fem_flag.scene` set to values of every type, misspelt keys, unknown keys, deleted keys,
sections replaced by scalars), writes them as TOML, optionally corrupts the TOML text (truncation,
stray quotes, duplicated lines, i.e. duplicate keys or tables, brackets) and adds ``--set``
overrides (well-formed, misspelt, unknown and malformed).  Every example goes through
``fem_flag.cli.main(["run", path, "--out", dir, "--set=...", ...])`` with
:func:`fem_flag.runner.run` replaced by a stub (valid scenes are recorded, not run) and through
:func:`fem_flag.scene.load_scene` plus the CLI's override parsing.  The property: either the
command exits with status 2 and prints one stderr line ``fem-flag: error: ...`` which is the
library's message, names a key (or the file, for a TOML syntax error) and, when the example holds
a single certainly-wrong key or value, names exactly that key; or the scene is valid, and then it
survives :meth:`Scene.with_updates` unchanged.  A separate test runs three tiny valid scenes for
real through the CLI.

What the fuzzing found, and the fixes
-------------------------------------
* Non-finite numbers: ``output.bin_size = inf`` was accepted (pydantic's ``gt=0`` lets +inf
  through; the mesh builders happened to catch the other positive keys with their own message,
  and NaN failed ``gt=0`` with "greater than 0 (got nan)").  The scene models now refuse NaN and
  ±Inf for every float key: "``section.key``: input should be a finite number (got inf)".
* ``[time]`` with a tiny ``dt`` or a huge ``t_end`` (``dt = 5e-324``, ``t_end = 1e308, dt =
  1e-10``) raised ``OverflowError`` (``round(inf)`` in the step count); now "time.dt = ...: ...
  t_end/dt steps overflow".
* An integer of more than 4300 digits in a scene file or a ``--set`` value raised ``ValueError``
  from :mod:`tomllib` (Python's integer-string limit, not a ``TOMLDecodeError``), and a deeply
  nested array or inline table raised ``RecursionError``: both are now "not valid TOML" naming
  the file (``--set``: the value is taken as a string, which the schema then refuses by key).
* A scene path that is a directory or not UTF-8 raised ``IsADirectoryError`` /
  ``UnicodeDecodeError``; now "scene 'path' cannot be read: ...".
* ``--set name.x=1`` (a section that is a plain value in the scene) raised ``TypeError`` in
  :meth:`Scene.with_updates`; now "unknown key 'name.x': name is a value, not a table".
* ``--set`` values holding more than one TOML statement (``1\\nx = 2``) were cut to their first
  value silently; such a value is now taken as a string (and refused by the schema, by key).
  ``--set`` with an empty section or key (``mesh.=1``, ``.h_body=1``) is refused by
  ``_parse_set``; spaces round the key are stripped.
* Booleans were accepted as numbers (``polymer.De = true`` read as 1.0, ``polymer.dumbbells =
  true`` as one dumbbell); number keys now refuse booleans, naming the key.
* A missing or misspelt ``geometry.kind`` said "must be 'helix' or 'spheroid'" (no 'sheet', and
  nothing about the key being absent); it now says "missing key 'geometry.kind' ('helix',
  'spheroid' or 'sheet')", and a wrong kind lists all three.  Values shown in messages are cut to
  60 characters (a huge table made a very long line) and tuple items read ``geometry.box[0]``.

Not changed: tiny or huge *valid* sizes (``h_body = 5e-324``, ``lateral_size = 1e308``) still
validate; they describe an unmeshable scene rather than a malformed one.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import re
import string
import time
import tomllib
import types
import typing
from importlib import resources
from pathlib import Path
from unittest import mock

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from fem_flag import cli
from fem_flag import scene as scene_mod
from fem_flag.scene import Scene, SceneError, load_scene, scene_from_dict

# ---------------------------------------------------------------------------------------------
# the schema, read from the pydantic models so new keys are fuzzed without editing this file

SECTION_MODELS = {
    "mesh": scene_mod.MeshSpec,
    "flow": scene_mod.FlowSpec,
    "polymer": scene_mod.PolymerSpec,
    "time": scene_mod.TimeSpec,
    "output": scene_mod.OutputSpec,
}
GEOMETRY_MODELS = {
    "helix": scene_mod.HelixGeometry,
    "spheroid": scene_mod.SpheroidGeometry,
    "sheet": scene_mod.SheetGeometry,
}
TOP_LEVEL_STR = ("name", "description")
SECTIONS = ("geometry", *SECTION_MODELS)


def _kind_of(annotation) -> tuple:
    """Classify a field annotation: ('float',), ('int',), ('bool',), ('str',),
    ('literal', values), ('tuple', n)."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin is typing.Annotated:
        return _kind_of(args[0])
    if origin is typing.Literal:
        return ("literal", args)
    if origin is tuple:
        return ("tuple", len(args))
    if origin in (typing.Union, types.UnionType):
        (inner,) = [a for a in args if a is not type(None)]
        return _kind_of(inner)
    return ({float: "float", int: "int", bool: "bool", str: "str"}[annotation],)


def _fields(model) -> dict[str, tuple]:
    return {name: _kind_of(f.annotation) for name, f in model.model_fields.items()}


def schema_of(section: str, data: dict) -> dict[str, tuple]:
    """Keys of ``section`` for the scene ``data`` (the geometry's depend on its kind)."""
    if section == "geometry":
        geo = data.get("geometry")
        kind = geo.get("kind") if isinstance(geo, dict) else None
        return _fields(GEOMETRY_MODELS.get(kind if isinstance(kind, str) else "helix", scene_mod.HelixGeometry))
    return _fields(SECTION_MODELS[section])


FLOAT_KEYS = sorted(
    {(s, k) for s, m in SECTION_MODELS.items() for k, t in _fields(m).items() if t[0] in ("float", "tuple")}
    | {("geometry", k) for m in GEOMETRY_MODELS.values() for k, t in _fields(m).items() if t[0] in ("float", "tuple")}
)

# ---------------------------------------------------------------------------------------------
# valid base scenes

COARSE_HELIX = {"kind": "helix", "filament_radius": 0.2, "lateral_size": 6.0}
COARSE_MESH = {"h_body": 0.1, "h_far": 1.0}
TIME = {"dt": 0.1, "t_end": 1.0}

BASES: dict[str, dict] = {
    "helix": {"name": "coarse-helix", "geometry": COARSE_HELIX, "mesh": COARSE_MESH},
    "helix-fene": {"geometry": COARSE_HELIX, "mesh": COARSE_MESH, "time": TIME,
                   "polymer": {"model": "fene", "De": 1.0, "Gd": 0.5, "b": 40.0, "gamma": 0.1,
                               "region_radius": 2.4, "dumbbells": 100, "seed": 1}},
    "helix-oldroyd": {"geometry": COARSE_HELIX, "mesh": COARSE_MESH, "time": TIME,
                      "polymer": {"model": "oldroyd-b", "De": 1.0, "gamma": 0.1, "log_conformation": True}},
    "spheroid": {"geometry": {"kind": "spheroid", "semi_axes": [1.0, 0.35], "box": [4.0, 6.0, 6.0]},
                 "mesh": {"h_body": 0.2, "h_far": 1.0}},
    "spheroid-hookean": {"geometry": {"kind": "spheroid", "motion": "translation", "box": [12.0, 5.0, 5.0]},
                         "mesh": {"h_body": 0.2, "h_far": 1.0}, "flow": {"lateral_boundary": "no-slip"},
                         "polymer": {"model": "hookean", "De": 1.0, "Gd": 0.5}, "time": TIME},
    "sheet": {"geometry": {"kind": "sheet", "amplitude": 0.2}, "mesh": {"h_body": 0.05, "h_far": 0.5},
              "flow": {"penalty": 1e-6}},
    "sheet-oldroyd": {"geometry": {"kind": "sheet"}, "polymer": {"model": "oldroyd-b", "De": 0.5}, "time": TIME},
}
for _f in sorted(resources.files("fem_flag.scenes").iterdir(), key=lambda f: f.name):
    if _f.name.endswith(".toml"):
        BASES[_f.name[:-5]] = tomllib.loads(_f.read_text())

# ---------------------------------------------------------------------------------------------
# TOML writing (hypothesis makes the data; the text is ours, so syntax errors are deliberate)

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _toml_str(s: str) -> str:
    out = []
    for c in s:
        if c in '"\\':
            out.append("\\" + c)
        elif ord(c) < 0x20 or ord(c) == 0x7F:
            out.append(f"\\u{ord(c):04x}")
        else:
            out.append(c)
    return '"' + "".join(out) + '"'


def _toml_key(k: str) -> str:
    return k if _BARE.match(k) else _toml_str(k)


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _toml_str(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def to_toml(data: dict) -> str:
    """Top-level values first, then one ``[table]`` per dict-valued key."""
    lines = [f"{_toml_key(k)} = {toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append(f"\n[{_toml_key(k)}]")
            lines += [f"{_toml_key(kk)} = {toml_value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------
# strategies

NAN, INF = float("nan"), float("inf")
SPECIAL_FLOATS = [NAN, INF, -INF, 1e308, -1e308, 5e-324, 1e-300, -0.0, 0.0, 1.0, -1.0, 0.5, 3.0, 1e-7]
identifiers = st.text(string.ascii_letters + string.digits + "_-", min_size=1, max_size=10)
scalars = st.one_of(
    st.text(max_size=10),
    st.integers(-(2**63), 2**63 - 1),
    st.floats(),
    st.sampled_from(SPECIAL_FLOATS),
    st.booleans(),
)
#: values of every TOML type: strings, ints, floats (NaN, ±Inf, huge, tiny...), booleans,
#: lists, nested tables, empty ones
any_value = st.recursive(
    scalars | st.just("") | st.just([]) | st.just({}),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(identifiers, inner, max_size=3),
    max_leaves=6,
)
non_finite = st.sampled_from([NAN, INF, -INF])


def plausible(kind: tuple, default) -> st.SearchStrategy:
    """Values of the right type near the default, so the examples reach the cross-key rules."""
    if kind[0] == "float":
        d = default if isinstance(default, (int, float)) and default else 1.0
        return st.sampled_from([0.0, -d, 0.5 * d, 0.9 * d, 1.1 * d, 2 * d, 10 * d]) | st.floats(0, 2 * abs(d))
    if kind[0] == "int":
        return st.integers(-2, 20_000)
    if kind[0] == "bool":
        return st.booleans()
    if kind[0] == "literal":
        return st.sampled_from(kind[1])
    if kind[0] == "tuple":
        return st.lists(st.floats(0.01, 15), min_size=kind[1], max_size=kind[1])
    return st.text(max_size=10)


def certainly_bad(kind: tuple) -> st.SearchStrategy:
    """Values no key of this kind accepts, whatever the other keys say."""
    structured = st.just([]) | st.just({}) | st.dictionaries(identifiers, scalars, min_size=1, max_size=2)
    if kind[0] in ("float", "int"):
        bad = non_finite | st.booleans() | structured | st.text("xyz ", min_size=1, max_size=5)
        if kind[0] == "int":
            bad = bad | st.sampled_from([0.5, 1e308, -2.25])
        return bad
    if kind[0] == "bool":
        return non_finite | structured | st.lists(st.booleans(), min_size=1, max_size=2)
    if kind[0] == "str":
        return non_finite | st.integers() | st.booleans() | structured
    if kind[0] == "literal":
        return non_finite | st.integers() | st.booleans() | structured | st.text(string.ascii_uppercase, max_size=5)
    n = kind[1]  # tuple of n finite positive numbers
    return (non_finite | st.booleans() | st.just({})
            | st.lists(st.floats(0.5, 2), max_size=n - 1)
            | st.lists(st.floats(0.5, 2), min_size=n + 1, max_size=n + 2)
            | st.lists(non_finite | st.booleans(), min_size=n, max_size=n))


def misspell(name: str) -> st.SearchStrategy:
    ops = [name + "s", name[:-1] + name[-1] * 2, name.upper(), "_" + name, name.replace("_", "-") + "x"]
    if len(name) > 2:
        ops += [name[1:], name[:1] + name[2:], name[1] + name[0] + name[2:]]
    return st.sampled_from([o for o in ops if o and o != name])


@st.composite
def file_mutation(draw, data: dict):
    """One change to the scene dictionary ``data`` (in place).

    Returns ``(certainly_bad, needle)``: ``needle`` is the text the error must contain when this
    is the only change and it is certainly bad.
    """
    sections = [s for s in SECTIONS if isinstance(data.get(s, {}), dict)]
    # weighted towards well-typed values, so that many examples reach the cross-key rules
    op = draw(st.sampled_from(["set"] * 6 + ["bad"] * 2 + ["misspell", "unknown", "delete", "section", "top"]))
    if op == "top":  # top-level keys: name, description, unknown ones, misspelt sections
        choice = draw(st.sampled_from(["str", "bad", "unknown", "misspell"]))
        if choice == "str":
            data[draw(st.sampled_from(TOP_LEVEL_STR))] = draw(st.text(max_size=20))
            return False, None
        if choice == "bad":
            key = draw(st.sampled_from(TOP_LEVEL_STR))
            data[key] = draw(certainly_bad(("str",)))
            return True, key
        if choice == "unknown":
            key = draw(identifiers.filter(lambda k: k not in SECTIONS + TOP_LEVEL_STR))
            data[key] = draw(any_value)
            return True, f"'{key}'"
        sec = draw(st.sampled_from(sections))
        wrong = draw(misspell(sec).filter(lambda k: k not in SECTIONS + TOP_LEVEL_STR))
        data[wrong] = data.pop(sec, {})
        return True, f"'{wrong}'"
    sec = draw(st.sampled_from(sections))
    table = data.setdefault(sec, {})
    keys = schema_of(sec, data)
    if op == "section":
        data[sec] = draw(scalars | st.lists(scalars, max_size=2))
        return True, sec
    if op == "delete":
        if table and draw(st.booleans()):
            del table[draw(st.sampled_from(sorted(table)))]
        else:
            data.pop(sec)
        return False, None
    if op == "unknown":
        key = draw(identifiers.filter(lambda k: k not in keys))
        table[key] = draw(any_value)
        return True, f"{sec}.{key}"
    key = draw(st.sampled_from(sorted(keys)))
    if op == "misspell":
        wrong = draw(misspell(key).filter(lambda k: k not in keys))
        table[wrong] = table.pop(key, None) if key in table else draw(any_value)
        if table[wrong] is None:
            table[wrong] = 1
        if key == "kind":  # the discriminator: its absence is the first thing wrong
            return True, "geometry.kind"
        return True, f"{sec}.{wrong}"
    if op == "bad":
        table[key] = draw(certainly_bad(keys[key]))
        return True, f"{sec}.{key}"
    default = None if sec == "geometry" else SECTION_MODELS[sec].model_fields[key].default
    table[key] = draw(st.sampled_from([plausible(keys[key], default)] * 3 + [any_value]).flatmap(lambda s: s))
    return False, None


@st.composite
def set_item(draw, data: dict):
    """One ``--set`` item for the scene ``data``; returns ``(item, certainly_bad, needle)``."""
    op = draw(st.sampled_from(["set"] * 5 + ["raw", "bad"] * 2 + ["misspell", "unknown", "malformed", "not-a-table"]))
    if op == "malformed":
        item = draw(st.sampled_from(["mesh", "mesh.h_body", "h_body=0.1", "=0.1", ".h_body=0.1", "mesh.=0.1",
                                     "=", "a=b=c", ".=", " . = 1"]))
        return item, True, "--set"
    if op == "not-a-table":
        key = draw(identifiers)
        return f"{draw(st.sampled_from(TOP_LEVEL_STR))}.{key}=1", True, key
    sec = draw(st.sampled_from(SECTIONS))
    keys = schema_of(sec, data)
    if op == "unknown":
        if draw(st.booleans()):
            wrong = draw(identifiers.filter(lambda k: k not in SECTIONS + TOP_LEVEL_STR))
            return f"{wrong}.{draw(identifiers)}={toml_value(draw(scalars))}", True, f"'{wrong}'"
        key = draw(identifiers.filter(lambda k: k not in keys))
        return f"{sec}.{key}={toml_value(draw(scalars))}", True, f"{sec}.{key}"
    key = draw(st.sampled_from(sorted(keys)))
    if op == "misspell":
        wrong = draw(misspell(key).filter(lambda k: k not in keys))
        return f"{sec}.{wrong}=1", True, f"{sec}.{wrong}"
    if op == "bad":
        bad = draw(certainly_bad(keys[key]))
        # a string is written raw, as a user would type it (the CLI takes unparsable text as a string)
        text = bad if isinstance(bad, str) and bad.strip() else toml_value(bad)
        return f"{sec}.{key}={text}", True, f"{sec}.{key}"
    if op == "raw":  # what a user types: bare words, bad quoting, several statements, huge numbers
        text = draw(st.sampled_from(["direct", '"abc', "'x", "1.2.3", "[1, 2", "{a = 1", "1\nx = 2", "1e999",
                                     "-1e999", "nan", "+inf", "1_000", "0x10", "", " ", "true", "[]", "{}",
                                     "9" * 5000, "[" * 2000 + "]" * 2000])
                    | st.text(max_size=8))
        return f"{sec}.{key}={text}", False, None
    default = None if sec == "geometry" else SECTION_MODELS[sec].model_fields[key].default
    value = draw(st.sampled_from([plausible(keys[key], default)] * 3 + [any_value]).flatmap(lambda s: s))
    return f"{sec}.{key}={toml_value(value)}", False, None


@st.composite
def corrupt(draw, text: str) -> str:
    """TOML syntax damage: truncation, stray quotes, duplicated lines (duplicate keys/tables), brackets."""
    lines = text.splitlines(keepends=True)
    op = draw(st.sampled_from(["truncate", "quote", "duplicate", "bracket", "junk"]))
    if op == "truncate":
        return text[: draw(st.integers(0, max(len(text) - 1, 0)))]
    if op == "duplicate" and lines:
        i = draw(st.integers(0, len(lines) - 1))
        j = draw(st.integers(i, len(lines)))
        return "".join(lines[:j] + [lines[i] if lines[i].endswith("\n") else lines[i] + "\n"] + lines[j:])
    pos = draw(st.integers(0, len(text)))
    insert = {"quote": draw(st.sampled_from(['"', "'", '"""'])),
              "bracket": draw(st.sampled_from(["[", "]", "[[", "{", "}"])),
              "junk": draw(st.sampled_from(["=", " = =", "\x00", "\\", "x", "\n= 1\n", "9" * 5000,
                                            "\nz = " + "[" * 3000 + "\n"]))}.get(op, "#")
    return text[:pos] + insert + text[pos:]


@st.composite
def examples(draw):
    """A scene file's text and ``--set`` items, with the needle of a lone certainly-bad change."""
    data = json.loads(json.dumps(BASES[draw(st.sampled_from(sorted(BASES)))]))
    changes = []
    for _ in range(draw(st.sampled_from([0, 1, 1, 1, 2, 3]))):
        changes.append(draw(file_mutation(data)))
    text = to_toml(data)
    broken = draw(st.integers(0, 5)) == 0
    if broken:
        text = draw(corrupt(text))
    sets = []
    for _ in range(draw(st.sampled_from([0, 0, 1, 1, 2]))):
        item, bad, needle = draw(set_item(data))
        sets.append(item)
        changes.append((bad, needle))
    needle = changes[0][1] if len(changes) == 1 and changes[0][0] and not broken else None
    return text, sets, needle


# ---------------------------------------------------------------------------------------------
# the two ways in, and the property


class _Ran(Exception):
    """Raised by the stub runner: the CLI accepted the scene and would have run it."""

    def __init__(self, scene):
        super().__init__("ran")
        self.scene = scene


def _stub_run(scene, *args, **kwargs):
    raise _Ran(scene)


def via_cli(path: Path, out: Path, sets: list[str]):
    """``(status, scene or None, stderr)`` of ``fem-flag run path --out out --set=...``."""
    argv = ["run", str(path), "--out", str(out)] + [f"--set={s}" for s in sets]
    err, outbuf = io.StringIO(), io.StringIO()
    with mock.patch("fem_flag.runner.run", _stub_run), contextlib.redirect_stderr(err), \
            contextlib.redirect_stdout(outbuf):
        try:
            status = cli.main(argv)
        except _Ran as ran:
            return None, ran.scene, err.getvalue()
        except SystemExit as exc:  # argparse's own usage errors also exit 2
            status = exc.code
    return status, None, err.getvalue()


def via_library(path: Path, sets: list[str]):
    """The scene, or the SceneError message, of load_scene + the CLI's --set parsing."""
    try:
        scene = load_scene(path)
        overrides = cli._parse_set(sets)
        return scene.with_updates(**overrides) if overrides else scene
    except SceneError as err:
        return str(err)


_NAMES_KEY = re.compile(r"\b(name|description|geometry|mesh|flow|polymer|time|output)\b|unknown key|--set")
PREFIX = "fem-flag: error: "


def _parses(text: str) -> bool:
    try:
        tomllib.loads(text)
    except BaseException:  # TOMLDecodeError, ValueError (digit limit), RecursionError
        return False
    return True


def check_example(path: Path, out: Path, text: str, sets: list[str], needle: str | None) -> None:
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    t0 = time.perf_counter()
    status, ran, stderr = via_cli(path, out, sets)
    lib = via_library(path, sets)
    assert time.perf_counter() - t0 < 10, "validation took over 10 s"
    assert "Traceback" not in stderr
    if ran is not None:  # (b) a valid scene: the library agrees, and it survives an update
        assert isinstance(ran, Scene) and isinstance(lib, Scene), lib
        assert ran.hash() == lib.hash()
        assert ran.with_updates().hash() == ran.hash()
        assert stderr == ""
        event("valid scene")
        return
    # (a) a user error: status 2, one line, the library's message, naming a key or the file
    assert status == 2, (status, stderr)
    lines = stderr.splitlines()
    assert len(lines) == 1 and stderr.endswith("\n") and "\n" not in stderr[:-1], stderr
    assert lines[0].startswith(PREFIX), stderr
    msg = lines[0][len(PREFIX):]
    event("error: " + re.sub(r"'[^']*'|\(got .*\)|[-+]?\d[\w.+-]*", "_", msg)[:50])
    assert isinstance(lib, str) and msg == lib, (msg, lib)
    if not _parses(text):
        assert str(path) in msg and "not valid TOML" in msg, msg
    else:
        assert _NAMES_KEY.search(msg), msg
        if needle is not None:
            assert needle in msg, (needle, msg)


FUZZ = settings(max_examples=50, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                       HealthCheck.data_too_large])
FUZZ_SLOW = settings(FUZZ, max_examples=1000)


def _fuzz_scene_input(tmp_path, example):
    text, sets, needle = example
    check_example(tmp_path / "scene.toml", tmp_path / "out", text, sets, needle)


@FUZZ
@given(example=examples())
def test_fuzz_scene_input(tmp_path, example):
    _fuzz_scene_input(tmp_path, example)


@pytest.mark.slow
@FUZZ_SLOW
@given(example=examples())
def test_fuzz_scene_input_slow(tmp_path, example):
    _fuzz_scene_input(tmp_path, example)


@st.composite
def override_only(draw):
    """A valid base file and only ``--set`` items: the override path on its own."""
    data = BASES[draw(st.sampled_from(sorted(BASES)))]
    items = [draw(set_item(data)) for _ in range(draw(st.integers(1, 3)))]
    needle = items[0][2] if len(items) == 1 and items[0][1] else None
    return to_toml(data), [i[0] for i in items], needle


@FUZZ
@given(example=override_only())
def test_fuzz_set_overrides(tmp_path, example):
    _fuzz_scene_input(tmp_path, example)


@pytest.mark.slow
@FUZZ_SLOW
@given(example=override_only())
def test_fuzz_set_overrides_slow(tmp_path, example):
    _fuzz_scene_input(tmp_path, example)


# ---------------------------------------------------------------------------------------------
# fixed cases


@pytest.mark.parametrize("name", sorted(BASES))
def test_bases_are_valid(name):
    assert isinstance(scene_from_dict(BASES[name]), Scene)


def _base_with(section: str, key: str) -> dict:
    """A base scene in which ``section.key`` may be given (its kind, model and table exist)."""
    for base in BASES.values():
        if section == "geometry" and key not in schema_of("geometry", base):
            continue
        if section == "polymer" and key != "model" and base.get("polymer", {}).get("model") != "fene":
            continue
        if section == "time" and "time" not in base:
            continue
        return json.loads(json.dumps(base))
    raise LookupError(f"{section}.{key}")


@pytest.mark.parametrize("section,key", FLOAT_KEYS, ids=[f"{s}.{k}" for s, k in FLOAT_KEYS])
@pytest.mark.parametrize("value", [NAN, INF, -INF], ids=["nan", "inf", "-inf"])
def test_non_finite_refused_for_every_float_key(section, key, value):
    data = _base_with(section, key)
    kind = schema_of(section, data)[key]
    data.setdefault(section, {})[key] = [value] * kind[1] if kind[0] == "tuple" else value
    with pytest.raises(SceneError) as err:
        scene_from_dict(data)
    msg = str(err.value)
    assert f"{section}.{key}" in msg and "\n" not in msg, msg
    assert "finite" in msg, msg


@pytest.mark.parametrize("text", ["nan", "inf", "-inf", "+inf", "1e999"])
def test_non_finite_refused_through_set(tmp_path, text):
    path = tmp_path / "scene.toml"
    path.write_text(to_toml(BASES["helix"]))
    status, ran, stderr = via_cli(path, tmp_path / "out", [f"output.bin_size={text}", "mesh.h_far=2.0"])
    assert ran is None and status == 2
    assert stderr.startswith(PREFIX + "output.bin_size") and stderr.count("\n") == 1, stderr


@pytest.mark.parametrize("time_table,needle", [
    ({"dt": 5e-324}, "time.dt"),
    ({"dt": 1e-10, "t_end": 1e308}, "time.dt"),
    ({"dt": 1e308, "t_end": 1e-308}, "time.t_end"),
])
def test_step_count_overflow(time_table, needle):
    data = {**BASES["helix-fene"], "time": time_table}
    with pytest.raises(SceneError, match=re.escape(needle)):
        scene_from_dict(data)


@pytest.mark.parametrize("text", ["x = " + "1" * 5000, "x = " + "[" * 5000 + "]" * 5000,
                                  "x = " + "{a = " * 3000 + "1" + "}" * 3000])
def test_toml_limits_are_syntax_errors(tmp_path, text):
    path = tmp_path / "scene.toml"
    path.write_text(text)
    with pytest.raises(SceneError, match="not valid TOML") as err:
        load_scene(path)
    assert str(path) in str(err.value)


def test_unreadable_scene_files(tmp_path):
    (tmp_path / "dir.toml").mkdir()
    (tmp_path / "latin1.toml").write_bytes(b'name = "caf\xe9"\n')
    for p in (tmp_path / "dir.toml", tmp_path / "latin1.toml"):
        with pytest.raises(SceneError, match="cannot be read") as err:
            load_scene(p)
        assert str(p) in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("item,needle", [
    ("name.x=1", "unknown key 'name.x'"),
    ("description.x=1", "unknown key 'description.x'"),
    ("mesh.=1", "--set 'mesh.=1'"),
    (".h_body=1", "--set '.h_body=1'"),
    ("mesh.h_body=0.05\nmesh.h_far = 2", "mesh.h_body"),
    ("polymer.De=true", "polymer.De"),
    ("geometry.kind=cube", "'helix', 'spheroid' or 'sheet'"),
])
def test_set_edge_cases(item, needle):
    base = load_scene("helix-newtonian")
    with pytest.raises(SceneError) as err:
        base.with_updates(**cli._parse_set([item]))
    assert needle in str(err.value) and "\n" not in str(err.value), str(err.value)


def test_set_strips_spaces_round_the_key():
    s = load_scene("helix-newtonian").with_updates(**cli._parse_set([" mesh . h_far = 2.0"]))
    assert s.mesh.h_far == 2.0


@pytest.mark.parametrize("polymer", [{"De": True}, {"dumbbells": True}, {"gamma": False}])
def test_booleans_are_not_numbers(polymer):
    data = {**BASES["helix-fene"], "polymer": {**BASES["helix-fene"]["polymer"], **polymer}}
    (key,) = polymer
    with pytest.raises(SceneError, match=f"polymer.{key}"):
        scene_from_dict(data)


def test_missing_geometry_kind_is_named():
    with pytest.raises(SceneError, match=re.escape("missing key 'geometry.kind'")):
        scene_from_dict({"geometry": {"knd": "helix"}})


# ---------------------------------------------------------------------------------------------
# the valid path, for real: three tiny scenes through the command line


@pytest.fixture(scope="module")
def mesh_dir(tmp_path_factory):
    """One mesh cache for the three runs (they share the coarse helix mesh)."""
    return tmp_path_factory.mktemp("meshes")


@pytest.mark.parametrize("sets", [[], ["flow.penalty=1e-6"], ["flow.solver=direct", "output.bin_size=0.1"]],
                         ids=["file", "set-float", "set-string"])
def test_tiny_valid_scenes_run(tmp_path, monkeypatch, capsys, mesh_dir, sets):
    monkeypatch.setenv("FEM_FLAG_MESH_DIR", str(mesh_dir))
    path = tmp_path / "coarse.toml"
    path.write_text(to_toml({**BASES["helix"], "output": {"vtu": False, "png": False}}))
    out = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out)] + [f"--set={s}" for s in sets]) == 0
    report = json.loads(capsys.readouterr().out)
    numbers = [v for v in report["observables"].values() if isinstance(v, float)]
    assert numbers and all(math.isfinite(v) for v in numbers)
    written = json.loads((out / "results.json").read_text())["scene"]
    expected = load_scene(path).with_updates(**cli._parse_set(sets)).to_dict()
    assert written == expected and written["mesh"]["h_body"] == 0.1
