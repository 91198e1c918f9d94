"""The real Buddha's shadow on the desk photo against a rendered stand-in's (docs/desk.md,
"Soft light"): does the 23° sun fitted to the mug also give the Buddha's shadow depth?

The real statue is a stone Buddha *head* (about 21 cm tall, 15 cm across), not the Stanford
Happy Buddha of ``happy.obj`` (the original demo's synthetic object, a standing figure 2.4 x
taller than wide). So, as desk_soft_light.py does for the mug, a stand-in of the statue's
size is put where it stands: a solid of revolution about a vertical axis, its radius at each
height the half-width of the statue's silhouette (``SILHOUETTE_PX``, read off the photo and
back-projected onto the vertical plane through the axis, facing the camera); the axis at the
centre of the circle through three points of its footprint's front edge (``BASE_PX``, on the
desk), moved sideways to the silhouette's middle. ``happy.obj``, scaled to the same height on
the same axis, is rendered too, for comparison.

Across the shadow, at ``BEHIND_M`` behind the axis (desk points at fixed x, z from front to
back; the mug's shadow and the marker lie outside them), printed per object and sun radius:
both 20-80 % edge widths and core / lit, for the photo's radiance, for rho's over mu's direct
irradiance with ``dr``, and for the default method's composite over a uniform desk at the
render's own lit level (so the photo's real shadow is not counted twice). Writes the overlay
(the stand-in's outline cyan, its 23° shadow's half-depth line yellow, the profiles magenta)
to ``out/desk_buddha_shadow.png``, or to the path given with ``--overlay``.

With ``--sky HDR`` the file's fill is replaced by that sky (desk_fill_sky.py), which only the
default method reads as a sky O hides (``dr`` takes its median cut into crisp lights);
``--radii`` sets the sun radii (the overlay's is the file's), ``--stand-in-only`` leaves
``happy.obj`` out.

Usage: python scripts/desk_buddha_shadow.py [--overlay PNG] [--sky HDR] [--radii DEG ...] [--stand-in-only]
Needs ../shared/data beside the checkout (examples/desk reads it).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from desk_soft_light import (across, back_project, edge_width, normalised, over_uniform_desk,  # noqa: E402
                             sample, with_sky)

ROOT = Path(__file__).resolve().parents[1]
HAPPY_OBJ = ROOT.parent / "shared" / "data" / "desk" / "happy.obj"
PHOTO = ROOT.parent / "shared" / "data" / "desk" / "real_static_scene.png"
# Three points of the statue's bottom edge on the desk (left, front, right), in the photo.
BASE_PX = ((115.0, 257.0), (150.0, 263.0), (193.0, 250.0))
TOP_PX = (125.0, 90.0)  # the top of the ushnisha
# (row, left column, right column) of the statue's silhouette, read off 4x crops of the photo.
SILHOUETTE_PX = (
    (100, 114, 150), (110, 108, 163), (120, 100, 177), (130, 88, 185), (140, 82, 190),
    (150, 77, 196), (160, 75, 196), (170, 75, 196), (180, 74, 196), (190, 72, 196),
    (200, 78, 193), (210, 85, 193), (220, 90, 193), (230, 95, 193), (240, 100, 193),
)
BEHIND_M = (0.08, 0.11, 0.14)  # profiles behind the axis (along -x)
PROFILE_Z_M = (0.11, 0.30)  # front (lit desk before the marker's paper) to back (before the wall)
# Regions the profiles must stay out of: the marker's paper and the real mug's shadow (x, z boxes, m).
KEEP_OUT_M = {"marker paper": ((-0.08, 0.08), (-0.08, 0.08)), "mug's shadow": ((-0.42, -0.13), (0.10, 0.28))}
# The light volume for the default method: a 0.4 m cube over the statue and its shadow (the
# file's is over the bunny, and would leave both outside).
VOLUME_M = ((-0.12, -0.08, 0.02), (0.28, 0.32, 0.42))
OVERLAY_CROP_PX = ((50, 70), (350, 290))  # (left, top), (right, bottom) of the photo


def axis_plane_point(cam, px, axis_xz):
    """(height m, sideways offset m, the sideways unit vector) of pixel ``px`` on the vertical
    plane through the axis facing the camera: where a solid of revolution's silhouette lies."""
    rotation, t = cam.world_to_camera[:3, :3], cam.world_to_camera[:3, 3]
    eye = -rotation.T @ t
    ray = np.array([(px[0] - cam.K[0, 2]) / cam.K[0, 0], (px[1] - cam.K[1, 2]) / cam.K[1, 1], 1.0]) @ rotation
    axis = np.array([axis_xz[0], 0.0, axis_xz[1]])
    normal = (axis - eye) * [1.0, 0.0, 1.0]
    normal /= np.linalg.norm(normal)
    point = eye + normal @ (axis - eye) / (normal @ ray) * ray
    return float(point[1]), float((point - axis) @ np.cross([0.0, 1.0, 0.0], normal)), np.cross([0.0, 1.0, 0.0], normal)


def placement(cam):
    """(axis x, axis z, [(height, radius)] from the desk to the top, the footprint circle's
    centre (x, z) and radius), all in metres."""
    p = np.array([back_project(cam, px, 0.0)[[0, 2]] for px in BASE_PX])
    # The circle through the three footprint points: |c - p_i|^2 equal for all i.
    a = 2.0 * (p[1:] - p[0])
    b = (p[1:] ** 2).sum(axis=1) - (p[0] ** 2).sum()
    centre = np.linalg.solve(a, b)
    base_radius = float(np.linalg.norm(p[0] - centre))
    axis = centre.copy()

    def silhouette(axis):
        return [[axis_plane_point(cam, (c, row), axis)[:2] for c in (left, right)] for row, left, right in SILHOUETTE_PX]

    for _ in range(3):  # the plane depends on the axis: settle it
        middle = float(np.mean([0.5 * (l[1] + r[1]) for l, r in silhouette(axis)]))
        axis = axis + middle * axis_plane_point(cam, TOP_PX, axis)[2][[0, 2]]
    sides = silhouette(axis)
    top = axis_plane_point(cam, TOP_PX, axis)[0]
    rings = sorted((0.5 * (l[0] + r[0]), 0.5 * abs(l[1] - r[1])) for l, r in sides)
    rings = [(0.0, base_radius)] + [ring for ring in rings if ring[0] > 0.01] + [(top, 0.0)]
    return float(axis[0]), float(axis[1]), rings, centre, base_radius


def lathe(rings, n=48):
    """A closed solid of revolution about +y: ``rings`` = [(height, radius)], bottom to top."""
    angles = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    circle = np.stack([np.cos(angles), np.zeros(n), np.sin(angles)], axis=1)
    caps = [[0.0, 0.0, 0.0], [0.0, rings[-1][0], 0.0]]
    vertices = np.concatenate([circle * r + [0.0, h, 0.0] for h, r in rings] + [caps])
    bottom, top = len(rings) * n, len(rings) * n + 1
    faces = []
    for k in range(len(rings) - 1):
        for i in range(n):
            j = (i + 1) % n
            faces += [[k * n + i, k * n + j, (k + 1) * n + j], [k * n + i, (k + 1) * n + j, (k + 1) * n + i]]
    faces += [[bottom, (i + 1) % n, i] for i in range(n)]
    last = (len(rings) - 1) * n
    faces += [[top, last + i, last + (i + 1) % n] for i in range(n)]
    return vertices, np.array(faces)


def both_edges(profile, zs):
    """(front, back) 20-80 % edge widths (m) of a normalised profile."""
    return edge_width(profile, zs), edge_width(profile[::-1], zs[::-1])


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--overlay", type=Path, default=ROOT / "out" / "desk_buddha_shadow.png")
    parser.add_argument("--sky", type=Path, help="replace the file's fill by this sky (desk_fill_sky.py)")
    parser.add_argument("--radii", type=float, nargs="+", help="sun radii, degrees (default: 0 and the file's)")
    parser.add_argument("--stand-in-only", action="store_true", help="leave happy.obj out")
    args = parser.parse_args(argv)

    from deltafield.methods import open_renderer
    from deltafield.scene.loader import load_scene
    from deltafield.scene.model import MeshInstance, VolumeBounds
    from deltafield.scene.reading import read_mesh

    scene = with_sky(load_scene(ROOT / "examples" / "desk" / "scene.toml"), args.sky)
    file_radius = scene.lights[0].angular_radius_deg
    radii = args.radii or [0.0, file_radius]
    cam = scene.camera
    axis_x, axis_z, rings, centre, base_radius = placement(cam)
    height = rings[-1][0]
    print(f"footprint circle: centre x = {centre[0]:.3f}, z = {centre[1]:.3f} m, radius {base_radius:.3f} m")
    print(f"axis at x = {axis_x:.3f}, z = {axis_z:.3f} m; height {height:.3f} m, widest "
          f"{2 * max(r for _, r in rings):.3f} m across")
    print("stand-in rings (height, radius) cm: " + ", ".join(f"({100 * h:.1f}, {100 * r:.1f})" for h, r in rings))
    placed = np.eye(4)
    placed[:3, 3] = [axis_x, 0.0, axis_z]
    stand_in = MeshInstance("buddha stand-in", *lathe(rings), placed, np.array([0.5, 0.5, 0.5]))
    _, happy_v, happy_f, _ = read_mesh(HAPPY_OBJ, "happy.obj")
    lo, hi = happy_v.min(axis=0), happy_v.max(axis=0)
    k = height / (hi[1] - lo[1])
    happy_placed = np.diag([k, k, k, 1.0])
    happy_placed[:3, 3] = [axis_x - k * (lo[0] + hi[0]) / 2, -k * lo[1], axis_z - k * (lo[2] + hi[2]) / 2]
    happy = MeshInstance("happy", happy_v, happy_f, happy_placed, np.array([0.5, 0.5, 0.5]))
    print(f"happy.obj at the same height: k = {k:.5f}, {100 * k * (hi[0] - lo[0]):.1f} x "
          f"{100 * k * (hi[2] - lo[2]):.1f} cm footprint (x by z)")

    profiles = {}
    for behind in BEHIND_M:
        zs, points = across(axis_x - behind, *PROFILE_Z_M)
        for name, ((x0, x1), (z0, z1)) in KEEP_OUT_M.items():
            inside = (points[:, 0] > x0) & (points[:, 0] < x1) & (points[:, 2] > z0) & (points[:, 2] < z1)
            assert not inside.any(), f"the profile {behind} m behind crosses the {name}"
        profiles[behind] = zs, points
    photo = np.asarray(scene.background_rgb, np.float64).mean(axis=2)

    real = {}

    def report(label, image, hidden):
        """One line per profile: edge widths, where the shadow is below half depth, core / lit,
        RMS against the photo's normalised profile; none where O hides part of the profile."""
        for behind, (zs, points) in profiles.items():
            if sample(cam, hidden.astype(np.float32), points).max() > 0.0:
                print(f"  {label}, {100 * behind:.0f} cm behind: partly hidden by the object")
                continue
            profile, depth = normalised(sample(cam, image, points))
            front, back = both_edges(profile, zs)
            dark = zs[profile < 0.5]
            rms = ""
            if behind in real:
                rms = f", RMS against the photo {np.sqrt(np.mean((profile - real[behind]) ** 2)):.3f}"
            print(f"  {label}, {100 * behind:.0f} cm behind: edges {100 * front:.1f} / {100 * back:.1f} cm, "
                  f"half depth z = {dark.min():.3f}..{dark.max():.3f} m, core/lit {depth:.3f}{rms}")
            if label == "photo":
                real[behind] = profile

    print("photo (radiance):")
    report("photo", photo, np.zeros(photo.shape, bool))
    half_depth = {}
    volume = VolumeBounds(np.array(VOLUME_M[0]), np.array(VOLUME_M[1]))
    for obj in (stand_in,) if args.stand_in_only else (stand_in, happy):
        print(f"{obj.name}:")
        for degrees in radii:
            sun = dataclasses.replace(scene.lights[0], angular_radius_deg=degrees)
            lit = dataclasses.replace(scene, synthetic=[obj], lights=[sun] + list(scene.lights[1:]), volume=volume)
            with open_renderer(lit.with_settings(method="dr", rsm_resolution=1024)) as renderer:
                renderer.render_frame()
                ratio = renderer.read("direct_irradiance").mean(axis=2) / \
                    np.maximum(renderer.read("direct_irradiance_mu").mean(axis=2), 1e-9)
                mask = renderer.images().mask
            report(f"{degrees:4.1f} deg, dr rho/mu", ratio, mask)
            if obj is stand_in:
                half_depth[degrees] = ratio, mask
            report(f"{degrees:4.1f} deg, {scene.settings.method} composite/desk", *over_uniform_desk(lit))

    photo_bgr = cv2.imread(str(PHOTO))
    overlay = photo_bgr.copy()
    ratio, mask = half_depth.get(file_radius, half_depth[radii[-1]])
    shadow = ((ratio < 0.5 * (1 + ratio[~mask].min())) & ~mask).astype(np.uint8)
    for region, colour in ((mask.astype(np.uint8), (255, 255, 0)), (shadow, (0, 255, 255))):
        contours, _ = cv2.findContours(region, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(overlay, contours, -1, colour, 1)
    for zs, points in profiles.values():
        p = (np.c_[points[[0, -1]], np.ones(2)] @ cam.world_to_camera.T)[:, :3] @ cam.K.T
        uv = (p[:, :2] / p[:, 2:]).round().astype(int)
        cv2.line(overlay, tuple(uv[0]), tuple(uv[1]), (255, 0, 255), 1)
    # The photo and the overlay side by side, the statue and its shadow 1.5 x (as desk_light_check.png).
    (x0, y0), (x1, y1) = OVERLAY_CROP_PX
    panels = [cv2.resize(im[y0:y1, x0:x1], None, fx=1.5, fy=1.5, interpolation=cv2.INTER_CUBIC)
              for im in (photo_bgr, overlay)]
    gap = np.full((panels[0].shape[0], 8, 3), 255, np.uint8)
    args.overlay.parent.mkdir(parents=True, exist_ok=True)
    side_by_side = np.concatenate([panels[0], gap, panels[1]], axis=1)
    cv2.imwrite(str(args.overlay), side_by_side, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    print(f"overlay: {args.overlay}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
