"""Per-pixel solid angle, direction and angular size of a probe image.

Every pixel is cut into s x s sub-cells. A fisheye sub-cell's solid angle is the area of
the spherical quadrilateral through the directions of its four corners (two spherical
triangles, Van Oosterom & Strackee), corners outside the image circle moved onto it at the
same azimuth; neighbouring cells share corners, so the areas tile the sphere without gaps
or overlaps and a whole image circle sums to exactly 2 pi, whatever the lens distortion. A
latlong sub-cell's area is analytic, ``dphi (cos theta_top - cos theta_bottom)``, and the
image sums to 4 pi. A sub-cell is dropped when the world elevation of its centre
(asin(d_world.y)) is below the minimum elevation. Why, and how many sub-cells:
docs/probe.md, "Solid angle of a pixel".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .mapping import ProbeMapping

# Pixel corners evaluated per chunk of sub-cell rows, to bound memory on large photos.
CHUNK_POINTS = 1 << 20


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0.0, n, 1.0)


@dataclass(frozen=True, eq=False)
class PixelGeometry:
    """Per-pixel solid angle, direction and angular size of one probe image."""

    omega_sr: np.ndarray  # (H, W) solid angle of the pixel's used part (0 = ignored)
    dir_world: np.ndarray  # (H, W, 3) unit, solid-angle centroid of the used part
    step_x_rad: np.ndarray  # (H, W) angular width (0 where ignored)
    step_y_rad: np.ndarray  # (H, W) angular height (0 where ignored)
    subdivisions: int


def default_subdivisions(width: int, height: int) -> int:
    """Sub-cells per pixel side: fine on small probes, 1 on large photos (cost ~ s^2 W H)."""
    pixels = width * height
    return 4 if pixels <= 300_000 else 2 if pixels <= 2_000_000 else 1


def pixel_geometry(mapping: ProbeMapping, min_elevation_deg: float = -90.0, subdivisions: int | None = None) -> PixelGeometry:
    """Solid angle and direction of every pixel (see "Solid angle" in the module docstring)."""
    w, h = mapping.width, mapping.height
    s = default_subdivisions(w, h) if subdivisions is None else int(subdivisions)
    to_world = mapping.local_to_world
    clip_below = min_elevation_deg > -90.0
    min_up = math.sin(math.radians(min_elevation_deg)) - 1e-12

    omega = np.zeros((h, w))
    dir_sum = np.zeros((h, w, 3))
    rows_per_chunk = max(1, CHUNK_POINTS // ((w * s + 1) * s))
    for r0 in range(0, h, rows_per_chunk):
        r1 = min(h, r0 + rows_per_chunk)
        area, d_local = _subcell_areas(mapping, r0, r1, s)
        d_world = d_local @ to_world.T
        if clip_below:
            area = np.where(d_world[..., 1] >= min_up, area, 0.0)
        n = r1 - r0
        omega[r0:r1] = area.reshape(n, s, w, s).sum(axis=(1, 3))
        dir_sum[r0:r1] = (area[..., None] * d_world).reshape(n, s, w, s, 3).sum(axis=(1, 3))

    dir_world = _unit(dir_sum)
    # Ignored pixels have no centroid: their centre's direction stands in for it.
    rows, cols = np.nonzero(omega <= 0.0)
    dir_world[rows, cols], _ = mapping.pixel_to_world(cols.astype(np.float64), rows.astype(np.float64))

    # Angular extent of each pixel from the directions of its corners: the mean of its top
    # and bottom edges (width) and of its left and right edges (height). Median cut uses
    # it to split regions across their longest side (Debevec's cos-latitude scaling falls
    # out of it for latlong probes).
    cu, cv = np.meshgrid(np.arange(w + 1) - 0.5, np.arange(h + 1) - 0.5)
    corner, _ = mapping.pixel_to_local(cu, cv)
    edge_x = _angle(corner[:, :-1], corner[:, 1:])  # (h+1, w)
    edge_y = _angle(corner[:-1, :], corner[1:, :])  # (h, w+1)
    used = omega > 0.0
    step_x = np.where(used, 0.5 * (edge_x[:-1] + edge_x[1:]), 0.0)
    step_y = np.where(used, 0.5 * (edge_y[:, :-1] + edge_y[:, 1:]), 0.0)
    return PixelGeometry(omega_sr=omega, dir_world=dir_world, step_x_rad=step_x, step_y_rad=step_y, subdivisions=s)


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between unit vectors, accurate for small angles."""
    return 2.0 * np.arcsin(np.clip(np.linalg.norm(a - b, axis=-1) / 2.0, 0.0, 1.0))


def _subcell_areas(mapping: ProbeMapping, r0: int, r1: int, s: int) -> tuple[np.ndarray, np.ndarray]:
    """Solid angle (n s, W s) and unit local centre direction (n s, W s, 3) of the
    sub-cells of pixel rows r0..r1-1."""
    w = mapping.width
    n_sub_rows = (r1 - r0) * s
    if mapping.is_latlong:
        h = mapping.height
        # Exact cell areas between parallels and meridians.
        phi_edges = 2.0 * math.pi * np.arange(w * s + 1) / (w * s)
        v_edges = r0 - 0.5 + np.arange(n_sub_rows + 1) / s
        theta_edges = np.clip(math.pi * v_edges / (h - 1), 0.0, math.pi)
        band = np.cos(theta_edges[:-1]) - np.cos(theta_edges[1:])
        area = band[:, None] * np.diff(phi_edges)[None, :]
        theta = 0.5 * (theta_edges[:-1] + theta_edges[1:])
        phi = 0.5 * (phi_edges[:-1] + phi_edges[1:])
        st = np.sin(theta)[:, None]
        d = np.stack(np.broadcast_arrays(st * np.sin(phi)[None, :], np.cos(theta)[:, None], -st * np.cos(phi)[None, :]), axis=-1)
        return area, d

    us = -0.5 + np.arange(w * s + 1) / s
    vs = r0 - 0.5 + np.arange(n_sub_rows + 1) / s
    uu, vv = np.meshgrid(us, vs)
    corner, inside = mapping.pixel_to_local(uu, vv)
    a, b, c, e = corner[:-1, :-1], corner[:-1, 1:], corner[1:, 1:], corner[1:, :-1]
    area = np.abs(_triangle_area(a, b, c) + _triangle_area(a, c, e))
    touches = inside[:-1, :-1] | inside[:-1, 1:] | inside[1:, 1:] | inside[1:, :-1]
    # Cells with every corner clamped lie on the circle's edge: their true area is 0.
    area = np.where(touches, area, 0.0)
    return area, _unit(a + b + c + e)


def _triangle_area(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Signed solid angle of the spherical triangle (a, b, c) (Van Oosterom & Strackee 1983)."""
    triple = np.einsum("...i,...i->...", a, np.cross(b, c))
    denom = 1.0 + np.einsum("...i,...i->...", a, b) + np.einsum("...i,...i->...", b, c) + np.einsum("...i,...i->...", c, a)
    return 2.0 * np.arctan2(triple, denom)
