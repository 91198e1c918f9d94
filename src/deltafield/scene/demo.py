"""The built-in demo scene, generated in code (no external files).

A white tabletop with a saturated red card standing at its left, a yellow
sphere in front of the card, and one directional light 30 degrees above the
horizon from the front right: it lights the card and throws the sphere's
shadow back and to the left, onto the table and the card's foot. The camera
looks from the front, a little left of the sphere, so that the side of the
sphere facing the card (lit by its red bounce only) is in view. The "photo" is a render of the real scene alone
(see ``deltafield demo``).
"""

from __future__ import annotations

import numpy as np

from .model import Camera, DirectionalLight, MeshInstance, Scene, Settings
from .shapes import quad_mesh, sphere_mesh, sphere_normals

TABLE_ALBEDO = (0.75, 0.75, 0.75)
CARD_ALBEDO = (0.85, 0.06, 0.05)
OBJECT_ALBEDO = (0.95, 0.75, 0.05)


def _quad(name, size_x, size_z, object_to_world, albedo) -> MeshInstance:
    verts, faces = quad_mesh(size_x, size_z)
    return MeshInstance(name, verts, faces, np.asarray(object_to_world, dtype=np.float64), np.array(albedo))


def look_at_world_to_camera(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """OpenCV world-to-camera (x right, y down, z forward) looking from eye at target."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    r = np.stack([x, y, z])
    m = np.eye(4)
    m[:3, :3] = r
    m[:3, 3] = -r @ eye
    return m


def demo_scene(width: int = 640, height: int = 480, settings: Settings | None = None) -> Scene:
    table = _quad("table", 1.6, 1.2, np.eye(4), TABLE_ALBEDO)
    # The card: a quad in the y-z plane at x = -0.22 facing +x, 0.5 m tall.
    card_to_world = np.array([[0, 1, 0, -0.22], [-1, 0, 0, 0.25], [0, 0, 1, 0.0], [0, 0, 0, 1]], dtype=np.float64)
    card = _quad("red_card", 0.5, 0.9, card_to_world, CARD_ALBEDO)
    sphere_vertices, sphere_faces = sphere_mesh(0.1)
    sphere_to_world = np.eye(4)
    sphere_to_world[:3, 3] = (-0.07, 0.1, 0.02)
    obj = MeshInstance("yellow_sphere", sphere_vertices, sphere_faces, sphere_to_world, np.array(OBJECT_ALBEDO),
                       normals_obj=sphere_normals(sphere_vertices))
    elevation, azimuth = np.radians(30.0), np.radians(50.0)
    towards_light = np.array([np.sin(azimuth) * np.cos(elevation), np.sin(elevation), np.cos(azimuth) * np.cos(elevation)])
    light = DirectionalLight(-towards_light, np.array([3.0, 3.0, 3.0]))
    f = 0.9 * width
    k = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]])
    camera = Camera(width, height, k, np.zeros(5), look_at_world_to_camera((-0.02, 0.4, 0.9), (-0.1, 0.08, 0.0)))
    return Scene(camera, np.zeros((height, width, 3), np.float32), [table, card], [obj], [light],
                 settings or Settings(), None, "<demo>", render_background=True)
