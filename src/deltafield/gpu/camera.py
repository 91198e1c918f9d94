"""OpenCV pinhole camera -> OpenGL clip space.

Pixel (i, j) has its centre at (u, v) = (i, j) in OpenCV; in the framebuffer it
is the pixel whose centre is at window (i + 0.5, j + 0.5). We do not flip y:
framebuffer row j is image row j (row 0 = top), so textures read back in image
order with no flips anywhere.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..scene.model import Camera


def projection_matrix(camera: Camera, z_near: float, z_far: float) -> np.ndarray:
    """Clip-from-camera matrix for OpenCV camera coordinates (x right, y down, z forward)."""
    w, h = camera.width, camera.height
    proj = np.zeros((4, 4))
    proj[0, 0] = 2.0 * camera.fx / w
    proj[0, 2] = 2.0 * (camera.cx + 0.5) / w - 1.0
    proj[1, 1] = 2.0 * camera.fy / h
    proj[1, 2] = 2.0 * (camera.cy + 0.5) / h - 1.0
    proj[2, 2] = (z_far + z_near) / (z_far - z_near)
    proj[2, 3] = -2.0 * z_far * z_near / (z_far - z_near)
    proj[3, 2] = 1.0
    return proj


def clip_from_world(camera: Camera, z_near: float, z_far: float) -> np.ndarray:
    return projection_matrix(camera, z_near, z_far) @ camera.world_to_camera


def project_points(camera: Camera, pos_world: np.ndarray) -> np.ndarray:
    """(n, 3) world points -> (n, 2) pixel coordinates (u, v) as the GPU rasterises
    them (no distortion; the composite applies distortion by remapping)."""
    clip = clip_from_world(camera, 0.01, 100.0) @ np.c_[pos_world, np.ones(len(pos_world))].T
    ndc = clip[:2] / clip[3]
    u = (ndc[0] + 1.0) * 0.5 * camera.width - 0.5
    v = (ndc[1] + 1.0) * 0.5 * camera.height - 0.5
    return np.stack([u, v], axis=1)


def depth_range(camera: Camera, lo: np.ndarray, hi: np.ndarray, focus=None) -> tuple[float, float]:
    """(near, far) camera depths holding the box (lo, hi), near at most a
    ten-thousandth of far; with ``focus`` = (lo, hi), a box that must not be cut
    (the volume about O), near also at most half its nearest depth: a real
    ground 100 km wide under a tabletop would otherwise put near 10 m away."""
    def depths(a, b):
        corners = np.array([[x, y, z] for x in (a[0], b[0]) for y in (a[1], b[1]) for z in (a[2], b[2])])
        return (corners @ camera.world_to_camera[:3, :3].T + camera.world_to_camera[:3, 3])[:, 2]

    zc = depths(lo, hi)
    z_far = max(float(zc.max()) * 1.05, 1e-3 * float(np.linalg.norm(np.asarray(hi) - np.asarray(lo))))
    z_near = max(float(zc.min()) * 0.95, z_far * 1e-4)
    if focus is not None:
        zf = depths(*focus)
        extent = float(np.linalg.norm(np.asarray(focus[1]) - np.asarray(focus[0])))
        keep = 0.5 * float(zf.min()) if zf.min() > 0.0 else 1e-3 * extent
        z_near = min(z_near, max(keep, z_far * 1e-7))
    return z_near, z_far


def undistort_remap(camera: Camera) -> np.ndarray:
    """For every output (distorted, as photographed) pixel, the pinhole pixel it
    shows: (H, W, 2) float32. The identity when there is no distortion."""
    import cv2

    h, w = camera.height, camera.width
    jj, ii = np.mgrid[0:h, 0:w].astype(np.float64)
    if not camera.has_distortion:
        return np.stack([ii, jj], axis=-1).astype(np.float32)
    pts = np.stack([ii.ravel(), jj.ravel()], axis=-1)[:, None, :]
    und = cv2.undistortPoints(pts, camera.K, camera.distortion, P=camera.K)
    return und.reshape(h, w, 2).astype(np.float32)


def resized(camera: Camera, width: int, height: int) -> Camera:
    """The same camera with ``width`` x ``height`` pixels over the same field of
    view: pixel edges scale, not centres (pixel (i, j) has its centre at (i, j),
    so u + 0.5 scales); the distortion, in normalised coordinates, stays."""
    sx, sy = width / camera.width, height / camera.height
    k = np.array(camera.K, dtype=np.float64)
    k[0, 0] *= sx
    k[1, 1] *= sy
    k[0, 2] = (k[0, 2] + 0.5) * sx - 0.5
    k[1, 2] = (k[1, 2] + 0.5) * sy - 0.5
    return dataclasses.replace(camera, K=k, width=int(width), height=int(height))
