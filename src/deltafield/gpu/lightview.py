"""Light-space projections for reflective shadow maps.

Directional lights get an orthographic map fitted to the LPV box (where the
delta lives) with depth fitted to the whole scene, so occluders outside the box
still cast; spot lights a perspective map covering their outer cone, narrowed
to the box's angle where the box is ahead of them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..scene.model import DirectionalLight, SpotLight


@dataclass(frozen=True)
class LightView:
    view_proj: np.ndarray  # 4x4 world -> clip
    basis: np.ndarray  # 3x3 rows: right, up, forward (world)
    texel_area_m2: float  # directional only
    texel_tan_size: float  # spot only
    texel_size_m: float  # world size of a texel near the box, for shadow offsets
    depth_span_m: float = 0.0  # directional only: metres from the map's near plane to its far one


def _basis(forward: np.ndarray) -> np.ndarray:
    forward = forward / np.linalg.norm(forward)
    helper = np.array([0.0, 1.0, 0.0]) if abs(forward[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    right = np.cross(helper, forward)
    right /= np.linalg.norm(right)
    up = np.cross(forward, right)
    return np.stack([right, up, forward])


def _box_corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def directional_view(light: DirectionalLight, box_lo, box_hi, scene_lo, scene_hi, res: int) -> LightView:
    basis = _basis(np.asarray(light.direction_world, dtype=np.float64))
    box = _box_corners(box_lo, box_hi) @ basis.T
    scene = _box_corners(scene_lo, scene_hi) @ basis.T
    centre = 0.5 * (box.min(axis=0) + box.max(axis=0))
    half = 0.5 * float(np.max(box.max(axis=0)[:2] - box.min(axis=0)[:2]))
    # Relative to the scene's size, not metres (tests/test_invariance.py).
    margin = max(1e-3 * float(np.linalg.norm(np.asarray(scene_hi) - np.asarray(scene_lo))), 1e-30)
    z_near = float(scene[:, 2].min()) - margin
    z_far = float(max(scene[:, 2].max(), box[:, 2].max())) + margin
    # Orthographic: light-space x, y -> [-1, 1] around the box, z -> [-1, 1] near..far.
    proj = np.zeros((4, 4))
    proj[0, :3] = basis[0] / half
    proj[0, 3] = -centre[0] / half
    proj[1, :3] = basis[1] / half
    proj[1, 3] = -centre[1] / half
    proj[2, :3] = 2.0 * basis[2] / (z_far - z_near)
    proj[2, 3] = -(z_far + z_near) / (z_far - z_near)
    proj[3, 3] = 1.0
    texel = 2.0 * half / res
    return LightView(proj, basis, texel * texel, 0.0, texel, z_far - z_near)


def spot_view(light: SpotLight, scene_lo, scene_hi, box_lo, box_hi, res: int) -> LightView:
    basis = _basis(np.asarray(light.direction_world, dtype=np.float64))
    pos = np.asarray(light.position_world, dtype=np.float64)
    half_angle = np.radians(min(float(light.outer_deg), 85.0))
    tan_half = float(np.tan(half_angle))
    # Narrowed to the volume box where the whole box is ahead of the spot: O and
    # every shadow it casts (behind it, along the spot's rays) lie within the
    # box's angle, so the map's texels go where the delta is, as the
    # directional map's do (a wide spot far away had texels of a cell's size).
    box = (_box_corners(np.asarray(box_lo, dtype=np.float64), np.asarray(box_hi, dtype=np.float64)) - pos) @ basis.T
    if np.all(box[:, 2] > 0.0):
        tan_half = min(tan_half, float(np.max(np.abs(box[:, :2]) / box[:, 2:3])))
    lo, hi = np.minimum(scene_lo, box_lo), np.maximum(scene_hi, box_hi)
    corners = (_box_corners(lo, hi) - pos) @ basis.T
    # Relative to the scene's size, never in metres: a spot a millimetre from a
    # small scene keeps it in its map (tests/test_invariance.py).
    z_far = max(float(corners[:, 2].max()), 1e-3 * float(np.linalg.norm(hi - lo))) * 1.01
    z_near = z_far * 1e-3
    # Never beyond half the volume's nearest depth (a real ground 100 km wide
    # would put the near plane 100 m out, past O and its shadow).
    if box[:, 2].min() > 0.0:
        z_near = min(z_near, max(0.5 * float(box[:, 2].min()), z_far * 1e-7))
    view = np.eye(4)
    view[:3, :3] = basis
    view[:3, 3] = -basis @ pos
    proj = np.zeros((4, 4))
    proj[0, 0] = 1.0 / tan_half
    proj[1, 1] = 1.0 / tan_half
    proj[2, 2] = (z_far + z_near) / (z_far - z_near)
    proj[2, 3] = -2.0 * z_far * z_near / (z_far - z_near)
    proj[3, 2] = 1.0
    box_centre = 0.5 * (np.asarray(box_lo) + np.asarray(box_hi))
    distance = float(np.linalg.norm(box_centre - pos))
    return LightView(proj @ view, basis, 0.0, 2.0 * tan_half / res, 2.0 * tan_half / res * distance)


def light_view(light, grid_lo, grid_hi, scene_lo, scene_hi, res: int) -> LightView:
    """The view of either light kind: the volume box ``grid_lo..grid_hi`` is
    where the delta lives, ``scene_lo..scene_hi`` holds every occluder."""
    if isinstance(light, DirectionalLight):
        return directional_view(light, grid_lo, grid_hi, scene_lo, scene_hi, res)
    return spot_view(light, scene_lo, scene_hi, grid_lo, grid_hi, res)


def unit(v) -> tuple[float, float, float]:
    v = np.asarray(v, dtype=np.float64)
    return tuple(v / np.linalg.norm(v))


def set_light_uniforms(prog, light) -> None:
    """The uniforms of common/light.glsl for one light (those the program uses)."""
    values = {"u_light_dir_world": unit(light.direction_world)}
    if isinstance(light, DirectionalLight):
        values.update(u_light_kind=0, u_light_rgb=tuple(float(c) for c in light.irradiance_w_m2))
    elif isinstance(light, SpotLight):
        values.update(u_light_kind=1, u_light_rgb=tuple(float(c) for c in light.intensity_w_sr),
                      u_light_pos_world=tuple(float(c) for c in light.position_world),
                      u_cos_inner=float(np.cos(np.radians(light.inner_deg))),
                      u_cos_outer=float(np.cos(np.radians(light.outer_deg))),
                      u_inner_rad=float(np.radians(light.inner_deg)),
                      u_outer_rad=float(np.radians(light.outer_deg)))
    else:  # pragma: no cover - the loaders make only these two
        raise TypeError(f"unsupported light {type(light).__name__}")
    for name, value in values.items():
        if name in prog:
            prog[name].value = value
