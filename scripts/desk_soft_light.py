"""The desk's sun as a disc: its angular radius fitted to the real mug's penumbra, and
the shadow depths (docs/desk.md, "Soft light").

A cylinder the size of the real mug (radius from its rim, back-projected at its 9 cm
height) is put where the mug stands and lit by the file's lights with ``dr``; across
its shadow the ratio of rho's to mu's direct irradiance is sampled on the desk, and
the photo's radiance along the same profiles. Printed per radius: each profile's
20-80 % edge width, its core over the lit level at its ends, and the RMS difference of
the two normalised profiles; then the bunny's shadow in the composite over the photo.

With ``--sky HDR`` the file's fill is replaced by that sky (an environment light made by
desk_fill_sky.py), which only ``dvct`` reads as a sky O hides (``dr`` takes its median cut into crisp lights).
The default method's composite over a uniform desk at the lit level (``MUG_VOLUME_M``
over the mug) is sampled along the same profiles too.

Usage: python scripts/desk_soft_light.py [RADIUS_DEG ...] [--sky HDR]   (default: 0 8 12 16 20)
Needs ../shared/data beside the checkout (examples/desk reads it).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MUG_RIM_PX = ((379.0, 170.0), (444.0, 170.0))  # the rim's ends in the photo, at the mug's 9 cm
MUG_HEIGHT_M = 0.09
MUG_SHADOW_Z_M = 0.186  # the z of the mug's shadow's darkest line (docs/desk.md, "The light")
PROFILE_X_M = (-0.26, -0.285)  # across the mug's shadow, 8.5 and 11 cm behind its centre
BUNNY_BEHIND_M = (0.06, 0.085, 0.11)
# The light volume for the default method: a 0.4 m cube over the mug and its profiles (the
# file's is over the bunny, and would leave both outside).
MUG_VOLUME_M = ((-0.40, -0.08, 0.0), (0.0, 0.32, 0.40))


def back_project(cam, px, height):
    """The point at ``height`` above the desk (m) seen at pixel ``px`` (the photo has no distortion)."""
    rotation, t = cam.world_to_camera[:3, :3], cam.world_to_camera[:3, 3]
    eye = -rotation.T @ t
    ray = np.array([(px[0] - cam.K[0, 2]) / cam.K[0, 0], (px[1] - cam.K[1, 2]) / cam.K[1, 1], 1.0]) @ rotation
    return eye + (height - eye[1]) / ray[1] * ray


def sample(cam, image, points):
    """``image`` (H, W) bilinearly at the pixels of the world ``points`` (N, 3)."""
    p = (np.c_[points, np.ones(len(points))] @ cam.world_to_camera.T)[:, :3] @ cam.K.T
    uv = (p[:, :2] / p[:, 2:]).astype(np.float32)
    return cv2.remap(np.asarray(image, np.float32), uv[:, :1], uv[:, 1:], cv2.INTER_LINEAR)[:, 0]


def across(x, z0, z1, n=221):
    """``n`` desk points at ``x`` from z0 to z1 (m): a profile across a shadow travelling along -x."""
    zs = np.linspace(z0, z1, n)
    return zs, np.stack([np.full_like(zs, x), np.zeros_like(zs), zs], axis=1)


def normalised(profile):
    """(profile from its core 0 to the lit level 1, core / lit); lit: the brighter end."""
    lit = max(np.median(profile[:15]), np.median(profile[-15:]))
    return (profile - profile.min()) / (lit - profile.min()), profile.min() / lit


def edge_width(profile, zs):
    """The 20-80 % width (m) of a normalised profile's edge before its core (lower z)."""
    c = int(np.argmin(profile))
    zz, pp = zs[:c + 1][::-1], profile[:c + 1][::-1]
    return abs(np.interp(0.8, pp, zz) - np.interp(0.2, pp, zz))


def desk_irradiance(scene) -> np.ndarray:
    """(3,) the unshadowed horizontal desk's direct irradiance from the scene's lights and sky."""
    total = sum(light.irradiance_w_m2 * max(0.0, -float(light.direction_world[1])) for light in scene.lights)
    if scene.environment is not None:
        total = total + scene.environment.total_irradiance_w_m2()
    return np.asarray(total, np.float64)


def with_sky(scene, sky_path):
    """The scene with its fill replaced by the sky in ``sky_path``, or as is. The sun keeps
    the rest of the lit desk's irradiance (the photo's exposure was registered against it)."""
    if sky_path is None:
        return scene
    from deltafield.scene.environment import load_environment

    sky = load_environment(sky_path)
    sun = scene.lights[0]
    on_desk = -float(sun.direction_world[1])
    rest = (desk_irradiance(scene) - sky.total_irradiance_w_m2()) / on_desk
    sun = dataclasses.replace(sun, irradiance_w_m2=rest)
    print("sky " + str(sky_path) + ": sun's irradiance " + ", ".join(f"{e:.4f}" for e in rest) + " W/m^2")
    return dataclasses.replace(scene, lights=[sun], environment=sky)


def over_uniform_desk(scene):
    """(composite / desk, O's mask) of the default method over a uniform desk at the lit
    level (albedo / pi x desk_irradiance), so that the photo's real shadows are not counted:
    composite / desk is the render's own shadow."""
    from deltafield.methods import open_renderer

    desk_rgb = scene.real[0].albedo_rgb / np.pi * desk_irradiance(scene)
    desk = np.broadcast_to(desk_rgb, scene.background_rgb.shape[:2] + (3,)).astype(np.float32)
    with open_renderer(dataclasses.replace(scene, background_rgb=desk)) as renderer:
        renderer.render_frame()
        images = renderer.images()
    return images.composite.mean(axis=2) / desk_rgb.mean(), images.mask


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("radii", type=float, nargs="*", default=[0.0, 8.0, 12.0, 16.0, 20.0])
    parser.add_argument("--sky", type=Path, help="replace the file's fill by this sky (desk_fill_sky.py)")
    args = parser.parse_args(argv)

    from deltafield.methods import open_renderer
    from deltafield.scene.loader import load_scene
    from deltafield.scene.model import MeshInstance, VolumeBounds

    scene = with_sky(load_scene(ROOT / "examples" / "desk" / "scene.toml"), args.sky)
    cam = scene.camera
    rim = [back_project(cam, p, MUG_HEIGHT_M) for p in MUG_RIM_PX]
    radius = 0.5 * float(np.linalg.norm(rim[0] - rim[1]))
    centre_x = 0.5 * float(rim[0][0] + rim[1][0])
    print(f"mug: radius {radius:.4f} m at x = {centre_x:.4f}, z = {MUG_SHADOW_Z_M} m")
    photo = np.asarray(scene.background_rgb, np.float64).mean(axis=2)
    real = {}
    for x in PROFILE_X_M:
        zs, points = across(x, 0.08, 0.30)
        real[x], depth = normalised(sample(cam, photo, points))
        print(f"photo, {100 * (centre_x - x):.1f} cm behind: edge {100 * edge_width(real[x], zs):.1f} cm, "
              f"core/lit {depth:.3f}")
    n = 48
    a = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    ring = np.stack([np.cos(a), np.zeros(n), np.sin(a)], axis=1) * radius
    vertices = np.concatenate([ring, ring + [0.0, MUG_HEIGHT_M, 0.0], [[0, 0, 0], [0, MUG_HEIGHT_M, 0]]])
    faces = []
    for i in range(n):
        j = (i + 1) % n
        faces += [[i, j, n + j], [i, n + j, n + i], [2 * n, j, i], [2 * n + 1, n + i, n + j]]
    placed = np.eye(4)
    placed[:3, 3] = [centre_x, 0.0, MUG_SHADOW_Z_M]
    mug = MeshInstance("mug", vertices, np.array(faces), placed, np.array([0.8, 0.5, 0.3]))
    for degrees in args.radii:
        sun = dataclasses.replace(scene.lights[0], angular_radius_deg=degrees)
        lit = dataclasses.replace(scene, synthetic=[mug], lights=[sun] + list(scene.lights[1:]))
        with open_renderer(lit.with_settings(method="dr", rsm_resolution=1024)) as renderer:
            renderer.render_frame()
            ratio = renderer.read("direct_irradiance").mean(axis=2) / \
                np.maximum(renderer.read("direct_irradiance_mu").mean(axis=2), 1e-9)
        volume = VolumeBounds(np.array(MUG_VOLUME_M[0]), np.array(MUG_VOLUME_M[1]))
        over_desk, _ = over_uniform_desk(dataclasses.replace(lit, volume=volume))
        for label, image in (("", ratio), (f" {scene.settings.method} composite/desk,", over_desk)):
            for x in PROFILE_X_M:
                zs, points = across(x, 0.08, 0.30)
                profile, depth = normalised(sample(cam, image, points))
                rms = float(np.sqrt(np.mean((profile - real[x]) ** 2)))
                print(f"  {degrees:4.1f} deg,{label} {100 * (centre_x - x):.1f} cm behind: edge "
                      f"{100 * edge_width(profile, zs):.1f} cm, core/lit {depth:.3f}, RMS against the photo {rms:.3f}")
        with open_renderer(dataclasses.replace(scene, lights=[sun] + list(scene.lights[1:]))) as renderer:
            renderer.render_frame()
            images = renderer.images()
        over = images.composite.mean(axis=2) / np.maximum(images.background.mean(axis=2), 1e-6)
        cores = [float(sample(cam, over, across(-behind, -0.12, 0.12, 201)[1]).min()) for behind in BUNNY_BEHIND_M]
        print(f"  {degrees:4.1f} deg, the bunny ({scene.settings.method}) composite/photo at "
              + ", ".join(f"{100 * b:.1f} cm: {c:.3f}" for b, c in zip(BUNNY_BEHIND_M, cores)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
