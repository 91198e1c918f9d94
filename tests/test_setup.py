"""Context creation failures, volume placement, probe lights from a scene file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from deltafield.gpu.lpv import grid_for
from deltafield.scene.demo import demo_scene

GRACE = Path(__file__).resolve().parents[2] / "shared" / "data" / "probes" / "grace.hdr"


def _demo_in_a_fresh_process(out, **env):
    """Context failures are tested in a child process: drivers read their
    environment once per process."""
    import os
    import subprocess
    import sys

    run = subprocess.run([sys.executable, "-m", "deltafield.cli", "demo", "--out", str(out)],
                         env=os.environ | env, capture_output=True, text=True, timeout=120)
    return run.returncode, run.stderr.strip().splitlines()


def test_no_gl_context_is_one_clear_line(tmp_path):
    out = tmp_path / "out"
    code, err = _demo_in_a_fresh_process(out, DELTAFIELD_GL_BACKEND="no-such-backend")
    assert code == 2
    assert len(err) == 1 and err[0].startswith("deltafield: error:")
    assert "OpenGL" in err[0] and "Traceback" not in err[0]
    assert not out.exists()


def test_volume_moves_by_whole_cells_with_the_object():
    scene = demo_scene(64, 48)
    grid = grid_for(scene)
    for shift in ([0.0123, 0.0, -0.0371], [0.3, 0.0, 0.11]):
        moved = demo_scene(64, 48)
        m = moved.synthetic[0].object_to_world.copy()
        m[:3, 3] += shift
        moved.synthetic = [moved.synthetic[0].with_transform(m)]
        g = grid_for(moved)
        assert g.cell_size_m == grid.cell_size_m
        # the origin stays on the same world lattice of cells
        cells = (g.origin_world - grid.origin_world) / grid.cell_size_m
        assert np.allclose(cells, np.round(cells), atol=1e-9)
        # and the volume still holds the object
        lo, hi = moved.synthetic[0].bounds_world()
        assert np.all(lo >= g.origin_world) and np.all(hi <= g.max_world)


@pytest.mark.skipif(not GRACE.is_file(), reason="../shared/data/probes is not beside the checkout")
def test_scene_lit_by_a_probe(tmp_path):
    from deltafield.capture.probe import lights_from_probe
    from deltafield.scene.loader import load_scene

    text = (Path(__file__).resolve().parents[1] / "examples" / "tabletop" / "scene.toml").read_text()
    start = text.index("[[lights]]")
    end = text.index("[settings]")
    text = text[:start] + f'[[lights]]\ntype = "probe"\npath = "{GRACE}"\nmodel = "latlong"\nlights = 8\n\n' + text[end:]
    (tmp_path / "scene.toml").write_text(text)
    scene = load_scene(tmp_path / "scene.toml")
    want = lights_from_probe(GRACE, model="latlong", lights=8)
    assert len(scene.lights) == 8
    got = np.sum([light.irradiance_w_m2 for light in scene.lights], axis=0)
    assert np.allclose(got, np.sum([light.irradiance_w_m2 for light in want], axis=0))


def test_too_old_gl_names_the_version(tmp_path):
    out = tmp_path / "out"
    code, err = _demo_in_a_fresh_process(out, MESA_GL_VERSION_OVERRIDE="3.3")
    assert code == 2
    assert len(err) == 1 and "OpenGL 4.3" in err[0] and "offers 3.3" in err[0]
    assert not out.exists()


def test_mesh_texture_orientation(ctx, tmp_path):
    """A glTF quad whose image is red on top, green below: uv v = 1 is the image's top row."""
    import trimesh
    from PIL import Image

    from deltafield.methods import open_renderer
    from deltafield.imageio import srgb_to_linear
    from deltafield.scene.demo import look_at_world_to_camera
    from deltafield.scene.loader import load_scene

    img = np.zeros((4, 4, 3), np.uint8)
    img[:2] = (255, 0, 0)
    img[2:] = (0, 255, 0)
    verts = np.array([[-1, 0, -1], [-1, 0, 1], [1, 0, 1], [1, 0, -1]], float)
    uv = np.array([[0, 1], [0, 0], [1, 0], [1, 1]], float)  # z = -1 at v = 1
    quad = trimesh.Trimesh(verts, [[0, 1, 2], [0, 2, 3]], process=False,
                           visual=trimesh.visual.TextureVisuals(uv=uv, image=Image.fromarray(img)))
    quad.export(tmp_path / "quad.glb")
    pose = look_at_world_to_camera((0.0, 3.0, 0.0), (0.0, 0.0, 0.0), up=(0.0, 0.0, -1.0))
    rows = ",\n  ".join(str(list(r)) for r in pose.tolist())
    (tmp_path / "scene.toml").write_text(f"""
[camera]
width = 64
height = 64
intrinsics = {{ fx = 60.0, fy = 60.0, cx = 31.5, cy = 31.5 }}
world_to_camera = [
  {rows},
]
[background]
render_real_scene = true
[[real]]
mesh = "quad.glb"
albedo = "mesh"
[[lights]]
type = "directional"
direction = [0.0, -1.0, 0.0]
irradiance = [1.0, 1.0, 1.0]
[settings]
rsm_resolution = 32
lpv_resolution = 4
""")
    scene = load_scene(tmp_path / "scene.toml")
    renderer = open_renderer(scene, ctx)
    renderer.render_frame()
    albedo = renderer.read("gbuffer.albedo")[..., :3]
    # The camera's "up" is world -z, so the image's top rows see z < 0: the texture's top.
    red, green = srgb_to_linear(np.array([1.0, 0.0, 0.0])), srgb_to_linear(np.array([0.0, 1.0, 0.0]))
    assert np.allclose(albedo[20, 32], red, atol=0.02) and np.allclose(albedo[44, 32], green, atol=0.02)
    renderer.release()
