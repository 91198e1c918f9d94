"""Write the synthetic-real example scenes (the protocol of docs/evaluation.md).

For each validation scene description (the third lit by an HDR probe alone) (shared/validation/*/scene.json, read with
``load_gt_scene``), this writes into ``examples/<name>_synth/``:

* ``scene.toml``: the same scene in the TOML format; its background "photo" is
  ``mu.exr`` beside it, a path-traced render of the real scene alone; meshes
  refer to ``../shared/data/models`` (relative to the scene file);
* ``mu.exr``: the photo (Mitsuba, max_depth 3);
* ``reference/``: what ``deltafield reference --background-from-mu`` writes for
  it (mu.exr, rho.exr, composite.exr = rho, delta.exr = rho - mu off O,
  mask.png), the answer ``deltafield compare`` scores candidates against;
* ``reference_direct/``: the same at max_depth 2 (direct light only, half the
  spp) over the same photo: the delta a perfect shadows-only renderer gives;
* ``README.md``: how it was made.

Usage: python scripts/make_examples.py [--spp 2048] [--only bunny_corner]
Needs Mitsuba 3 (pip install 'deltafield[reference]'). About 2 minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
SCENES = {
    "bunny_corner": SHARED / "validation" / "public_bunny_corner" / "scene.json",
    "teapot_desk": SHARED / "validation" / "public_teapot_desk" / "scene.json",
    "spot_probe": SHARED / "validation" / "public_spot_probe" / "scene.json",  # lit by an HDR probe alone
}
MAX_DEPTH = 3
SEED = 0


def _matrix(m) -> str:
    rows = ",\n".join("  [" + ", ".join(repr(float(v)) for v in row) + "]" for row in np.asarray(m))
    return "[\n" + rows + ",\n]"


def _vec(v) -> str:
    return "[" + ", ".join(repr(float(x)) for x in v) + "]"


def toml_text(scene, raw: dict, scene_dir: Path, json_path: Path, spp: int) -> str:
    """The TOML of a gt-scene/1 description (``raw``: the JSON; ``scene``: it loaded)."""
    from deltafield.scene.model import DirectionalLight

    cam = scene.camera
    lines = [
        f"# {raw.get('description', raw.get('name', ''))}",
        f"# Made by scripts/make_examples.py from {os.path.relpath(json_path, ROOT)} (the same scene).",
        f"# The photo (mu.exr) is Mitsuba's path-traced real scene, max_depth {MAX_DEPTH}, {spp} spp;",
        "# reference/ holds the path-traced answer for `deltafield compare`.",
        "",
        "[camera]",
        f"width = {cam.width}",
        f"height = {cam.height}",
        f"intrinsics = {{ fx = {cam.fx!r}, fy = {cam.fy!r}, cx = {cam.cx!r}, cy = {cam.cy!r} }}",
        f"world_to_camera = {_matrix(cam.world_to_camera)}",
        "",
        "[background]",
        'image = "mu.exr"',
    ]
    for kind, objects in (("real", raw["real"]), ("synthetic", raw["synthetic"])):
        for obj in objects:
            lines += ["", f"[[{kind}]]", f'name = "{obj["name"]}"']
            if obj["type"] == "mesh":
                mesh = (json_path.parent / obj["file"]).resolve()
                lines.append(f'mesh = "{os.path.relpath(mesh, scene_dir)}"')
            else:
                lines += [f'shape = "{obj["type"]}"', f"size = {_vec(obj['size'])}"]
            # SCHEMA.md shades with the face normals: the path-traced answer is flat.
            lines += [f"object_to_world = {_matrix(obj['object_to_world'])}", f"albedo = {_vec(obj['albedo'])}",
                      'normals = "flat"']
    for light in scene.lights:
        lines += ["", "[[lights]]"]
        if isinstance(light, DirectionalLight):
            lines += ['type = "directional"', f"direction = {_vec(light.direction_world)}",
                      f"irradiance = {_vec(light.irradiance_w_m2)}"]
        else:
            lines += ['type = "spot"', f"position = {_vec(light.position_world)}",
                      f"direction = {_vec(light.direction_world)}", f"intensity = {_vec(light.intensity_w_sr)}",
                      f"inner_deg = {light.inner_deg!r}", f"outer_deg = {light.outer_deg!r}"]
    if scene.environment is not None:
        probe = Path(scene.environment.source).resolve()
        lines += ["", "[[lights]]", 'type = "environment"', f'path = "{os.path.relpath(probe, scene_dir)}"',
                  f"scale = {scene.environment.scale!r}", f"rotate_deg = {scene.environment.mapping.rotate_deg!r}"]
    lines += ["", "[settings]", "lpv_resolution = 32", "rsm_resolution = 512", ""]
    return "\n".join(lines)


def same_scene(a, b) -> None:
    """Fail unless the TOML scene ``b`` is the JSON scene ``a`` (geometry, camera, lights)."""
    assert np.allclose(a.camera.K, b.camera.K) and np.allclose(a.camera.world_to_camera, b.camera.world_to_camera)
    for xs, ys in ((a.real, b.real), (a.synthetic, b.synthetic)):
        assert len(xs) == len(ys)
        for x, y in zip(xs, ys):
            assert np.array_equal(x.faces, y.faces), x.name
            assert np.allclose(x.vertices_world, y.vertices_world, atol=1e-9), x.name
            assert np.allclose(x.albedo_rgb, y.albedo_rgb), x.name
            assert x.normals == y.normals == "flat", x.name
    assert len(a.lights) == len(b.lights)
    for x, y in zip(a.lights, b.lights):
        assert type(x) is type(y)
        for field in x.__dataclass_fields__:
            assert np.allclose(getattr(x, field), getattr(y, field)), field
    assert (a.environment is None) == (b.environment is None)
    if a.environment is not None:
        assert a.environment.scale == b.environment.scale
        assert a.environment.mapping.describe() == b.environment.mapping.describe()
        assert np.array_equal(a.environment.image_rgb, b.environment.image_rgb)


def build(name: str, json_path: Path, spp: int) -> None:
    import json

    from deltafield.imageio import encode_exr, write_files_atomically
    from deltafield.reference import reference_files, render_reference
    from deltafield.scene.gtjson import load_gt_scene
    from deltafield.scene.loader import load_scene

    out = ROOT / "examples" / f"{name}_synth"
    scene = load_gt_scene(json_path, background=None)
    start = time.perf_counter()
    result = render_reference(scene, spp=spp, max_depth=MAX_DEPTH, seed=SEED)
    seconds = time.perf_counter() - start
    write_files_atomically(out / "reference", reference_files(result.mu, result))
    # Direct light only, composited over the same photo (the depth-3 mu).
    direct = render_reference(scene, spp=spp // 2, max_depth=2, seed=SEED)
    write_files_atomically(out / "reference_direct", reference_files(result.mu, direct))
    raw = json.loads(json_path.read_text())
    text = toml_text(scene, raw, out, json_path, spp)
    readme = (f"# {name}_synth\n\n{raw.get('description', '')}\n\n"
              f"Generated by `python scripts/make_examples.py` from `{os.path.relpath(json_path, ROOT)}`: "
              f"Mitsuba 3 `path`, max_depth {MAX_DEPTH}, {spp} spp, seed {SEED}, {result.variant}, "
              f"{seconds:.0f} s. `mu.exr` is the photo of `scene.toml`; `reference/` is the answer; "
              f"`reference_direct/` the direct light alone (max_depth 2, {spp // 2} spp): what a perfect "
              f"shadows-only renderer would give:\n\n"
              f"    deltafield render examples/{name}_synth/scene.toml --method dlpv --out out/{name}\n"
              f"    deltafield compare examples/{name}_synth/reference out/{name}\n")
    write_files_atomically(out, {"mu.exr": encode_exr(result.mu), "scene.toml": text.encode(),
                                 "README.md": readme.encode()})
    loaded = load_scene(out / "scene.toml")
    same_scene(scene, loaded)
    assert np.array_equal(loaded.background_rgb, result.mu)
    print(f"{name}: {spp} spp in {seconds:.1f} s, {int(result.object_mask.sum())} object pixels; wrote {out}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spp", type=int, default=2048, help="samples per pixel (>= 512; default 2048)")
    parser.add_argument("--only", choices=sorted(SCENES), help="build one example")
    args = parser.parse_args(argv)
    if args.spp < 512:
        parser.error("--spp: at least 512 (a low-spp delta is noise, docs/reference.md)")
    for name, path in SCENES.items():
        if args.only in (None, name):
            build(name, path, args.spp)
    return 0


if __name__ == "__main__":
    sys.exit(main())
