"""Property-based tests (Hypothesis) of the scene schema through ``deltafield
render``: a valid small scene with one value changed at a random place.

* malformed (a wrong type, NaN or Inf, a number beyond every range, an unknown
  key): exactly one ``deltafield: error:`` line naming the file, exit 2, and
  the output folder (pre-populated) untouched;
* anything (also the changes that may or may not be valid: a list one longer
  or shorter, a key left out, zero, a negative, a tiny number): either a
  success with finite images, or that same clean refusal; never a traceback;
* valid extremes (numbers at the edges of the schema's own ranges, read from
  its JSON schema): finite images or a clean refusal, never NaN or Inf.

Bounded: a 32x24 camera, a tiny volume, ``max_examples`` below; the file runs
in well under a minute here.
"""

from __future__ import annotations

import contextlib
import copy
import io
import math
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

from helpers import write_toml

BASE = {
    "camera": {
        "width": 32, "height": 24,
        "intrinsics": {"fx": 30.0, "fy": 30.0, "cx": 15.5, "cy": 11.5, "distortion": [0.01, 0.0, 0.0, 0.0, 0.0]},
        "world_to_camera": [[1.0, 0.0, 0.0, 0.0], [0.0, -0.8, 0.6, 0.0], [0.0, -0.6, -0.8, 1.0], [0.0, 0.0, 0.0, 1.0]],
    },
    "background": {"render_real_scene": True},
    "real": [{"name": "floor", "shape": "quad", "size": [1.2, 1.2], "albedo": [0.7, 0.7, 0.7]}],
    "synthetic": [{"name": "box", "shape": "box", "size": [0.15, 0.15, 0.15], "albedo": [0.9, 0.4, 0.05],
                   "object_to_world": [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.075], [0.0, 0.0, 1.0, 0.0],
                                       [0.0, 0.0, 0.0, 1.0]]}],
    "lights": [
        {"type": "directional", "direction": [-0.5, -0.7, -0.3], "irradiance": [3.0, 3.0, 3.0]},
        {"type": "spot", "position": [0.3, 0.8, 0.3], "direction": [-0.3, -0.8, -0.3], "intensity": [2.0, 2.0, 2.0],
         "inner_deg": 20.0, "outer_deg": 30.0},
    ],
    "volume": {"min": [-0.4, -0.1, -0.4], "max": [0.4, 0.7, 0.4]},
    "settings": {"method": "dlpv", "lpv_resolution": 8, "propagation_steps": 4, "rsm_resolution": 32,
                 "vpl_offset_cells": 0.5, "object_occlusion": True, "exposure": 1.0, "volume_scale": 4.0},
}

PROFILE = settings(max_examples=60, deadline=None, derandomize=True, database=None,
                   suppress_health_check=[HealthCheck.too_slow])


def _paths(node, prefix=()):
    """(path, value) of every leaf (scalar) and every table (dict) of the scene."""
    if isinstance(node, dict):
        yield prefix, node
        for key, value in node.items():
            yield from _paths(value, prefix + (key,))
    elif isinstance(node, list):
        if all(not isinstance(x, (dict, list)) for x in node):
            yield prefix, node
        for i, value in enumerate(node):
            yield from _paths(value, prefix + (i,))
    else:
        yield prefix, node


ALL = list(_paths(BASE))
LEAVES = [(p, v) for p, v in ALL if not isinstance(v, (dict, list))]
NUMBERS = [(p, v) for p, v in LEAVES if isinstance(v, (int, float)) and not isinstance(v, bool)]
TABLES = [p for p, v in ALL if isinstance(v, dict)]
LISTS = [p for p, v in ALL if isinstance(v, list) and v and not isinstance(v[0], (dict, list))]
OPTIONAL = [("camera", "intrinsics", "distortion"), ("real", 0, "albedo"), ("real", 0, "name"),
            ("synthetic", 0, "object_to_world"), ("lights", 1, "inner_deg"), ("volume",), ("settings", "exposure")]


def _set(doc: dict, path: tuple, value) -> dict:
    out = copy.deepcopy(doc)
    node = out
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return out


def _drop(doc: dict, path: tuple) -> dict:
    out = copy.deepcopy(doc)
    node = out
    for key in path[:-1]:
        node = node[key]
    del node[path[-1]]
    return out


# What no field of the schema takes where a number, a flag or a name stands.
BAD_NUMBER = [math.nan, math.inf, -math.inf, 1e300, -1e300, "1.0", True, False, [1.0], {"value": 1.0}, "abc"]
BAD_FLAG = [1, 0, "true", 1.5, math.nan, [True]]
BAD_NAME = [1, 1.5, True, ["x"], {"x": 1}]


def _bad_value(original):
    if isinstance(original, bool):
        return st.sampled_from(BAD_FLAG)
    if isinstance(original, (int, float)):
        return st.sampled_from(BAD_NUMBER)
    return st.sampled_from(BAD_NAME)


@st.composite
def malformed(draw):
    kind = draw(st.sampled_from(["leaf", "leaf", "leaf", "unknown key", "method name"]))
    if kind == "unknown key":
        path = draw(st.sampled_from(TABLES))
        key = draw(st.sampled_from(["colour", "bogus_key", "Width", "lpv-resolution"]))
        return _set(BASE, path + (key,), draw(st.sampled_from([1.0, "x", True]))), f"{path}+{key}"
    if kind == "method name":
        path = draw(st.sampled_from([("settings", "method"), ("lights", 0, "type"), ("real", 0, "shape")]))
        return _set(BASE, path, "no_such_" + path[-1]), path
    path, original = draw(st.sampled_from(LEAVES))
    return _set(BASE, path, draw(_bad_value(original))), path


@st.composite
def anything(draw):
    """A change that may or may not be valid."""
    kind = draw(st.sampled_from(["number", "longer", "shorter", "drop"]))
    if kind == "number":
        path, _ = draw(st.sampled_from(NUMBERS))
        value = draw(st.sampled_from([0, 0.0, -1.0, 1e-300, -1e-300, 1e-7, 2.0 ** 24, 1e5, 16384]))
        return _set(BASE, path, value), path
    if kind in ("longer", "shorter"):
        path = draw(st.sampled_from(LISTS))
        value = copy.deepcopy(_get(BASE, path))
        value = value + [value[-1]] if kind == "longer" else value[:-1]
        return _set(BASE, path, value), path
    path = draw(st.sampled_from(OPTIONAL + [("camera", "width"), ("lights", 0, "direction"), ("real", 0, "size")]))
    return _drop(BASE, path), path


def _get(doc, path):
    for key in path:
        doc = doc[key]
    return doc


def _render(doc: dict):
    """``deltafield render`` of ``doc`` into a pre-populated folder: (rc, stderr
    lines, the folder's files before, after, the scene path)."""
    from deltafield.cli import main
    from deltafield.imageio import read_exr

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        scene = write_toml(tmp, doc)
        out = tmp / "out"
        out.mkdir()
        (out / "keep.txt").write_text("the user's own file")
        before = {p.name: p.read_bytes() for p in out.iterdir()}
        err, std = io.StringIO(), io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
            rc = main(["render", str(scene), "--out", str(out)])
        after = {p.name: p.read_bytes() for p in out.iterdir()}
        images = {name: read_exr(out / name) for name in ("composite.exr", "delta.exr") if (out / name).is_file()}
        return rc, err.getvalue().strip().splitlines(), before, after, str(scene), images


def _assert_clean_refusal(rc, lines, before, after, scene, what):
    assert rc == 2, f"{what}: exit {rc}, stderr {lines}"
    assert len(lines) == 1 and lines[0].startswith(f"deltafield: error: {scene}"), f"{what}: {lines}"
    assert after == before, f"{what}: the output folder changed"


@PROFILE
@given(malformed())
def test_a_malformed_value_is_one_error_line_exit_2_and_nothing_written(case):
    doc, where = case
    rc, lines, before, after, scene, _ = _render(doc)
    _assert_clean_refusal(rc, lines, before, after, scene, where)


def _assert_finite_or_refused(rc, lines, before, after, scene, images, what):
    if rc == 0:
        assert set(images) == {"composite.exr", "delta.exr"}, what
        for name, img in images.items():
            assert np.all(np.isfinite(img)), f"{what}: {name} holds NaN or Inf"
    else:
        _assert_clean_refusal(rc, lines, before, after, scene, what)


@PROFILE
@given(anything())
def test_any_change_renders_finite_images_or_is_refused_cleanly(case):
    doc, where = case
    _assert_finite_or_refused(*_render(doc), where)


def _leaf_schema(path: tuple) -> dict | None:
    """The JSON schema of a number at ``path`` of the scene (its bounds), or None."""
    from deltafield.scene.schema import SceneSpec

    root = SceneSpec.model_json_schema()
    defs = root.get("$defs", {})

    def resolve(node, doc):
        while True:
            if "$ref" in node:
                node = defs[node["$ref"].split("/")[-1]]
            elif "anyOf" in node or "oneOf" in node:
                options = [resolve(o, doc) for o in node.get("anyOf", node.get("oneOf"))]
                options = [o for o in options if o.get("type") != "null"]
                if isinstance(doc, dict) and "type" in doc:  # a light: the option its type names
                    options = [o for o in options if doc["type"] in str(o.get("properties", {}).get("type"))] \
                        or options
                node = next((o for o in options if _fits(o, doc)), options[0])
            else:
                return node

    node, doc = root, BASE
    for key in path:
        node = resolve(node, doc)
        if isinstance(key, int):
            items = node.get("prefixItems")
            node = items[key] if items else node.get("items", {})
        else:
            node = node.get("properties", {}).get(key, {})
        doc = doc[key]
    node = resolve(node, doc)
    return node if node.get("type") in ("number", "integer") else None


def _fits(schema: dict, value) -> bool:
    kind = schema.get("type")
    return {"object": isinstance(value, dict), "array": isinstance(value, list),
            "number": isinstance(value, (int, float)), "integer": isinstance(value, int),
            "string": isinstance(value, str), "boolean": isinstance(value, bool)}.get(kind, True)


def _edges(schema: dict) -> list:
    integer = schema.get("type") == "integer"
    edges = []
    for key, step in (("minimum", 0), ("maximum", 0), ("exclusiveMinimum", 1), ("exclusiveMaximum", -1)):
        if key in schema:
            v = schema[key]
            if integer:
                edges.append(int(v) + step)
            else:
                edges.append(float(v) if step == 0 else float(np.nextafter(v, math.inf * step)))
    return edges


EDGES = [(path, edge) for path, _ in NUMBERS if (s := _leaf_schema(path)) for edge in _edges(s)]


def test_the_edges_are_read_from_the_schema():
    found = dict(((p, e), True) for p, e in EDGES)
    assert (("settings", "exposure"), 1e9) in found and (("camera", "width"), 16384) in found
    assert (("lights", 0, "irradiance", 0), 1e9) in found and (("camera", "intrinsics", "fx"), 1e6) in found


@PROFILE
@given(st.lists(st.sampled_from(EDGES), min_size=1, max_size=3, unique_by=lambda e: e[0]))
def test_numbers_at_the_schemas_edges_render_finite_images_or_are_refused(edges):
    doc = BASE
    for path, value in edges:
        doc = _set(doc, path, value)
    _assert_finite_or_refused(*_render(doc), edges)
