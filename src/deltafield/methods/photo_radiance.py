"""The real scene's outgoing radiance from the photo (``dvct_real_radiance =
"photo"``; docs/radiometry.md, "Radiance from the photo").

A photo measures the radiance L every real surface the camera sees sends
towards it. Read as a Lambertian emitter, the patch a pixel sees (area A =
z^2 / (fx fy cos theta) at camera depth z, seen at angle theta) sends the flux
pi L A: one VPL per pixel, laid out as an RSM (pos_id, normal, flux; nothing
arriving) so that the injection passes take it as they take a light's. The
modelled VPLs of the lights' RSMs stay where the camera does not see: a texel
counts as seen where the camera's nearest pixel shows the same mesh within a
cell (or two pixel footprints) of it, and is dropped there.

Both run on the CPU at set-up (the static part: once per real scene and lights),
reading back the real scene's G-buffer and each RSM once.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

# A pixel seen this obliquely (cos theta) or more counts as this oblique: its
# patch's area 1 / cos would grow without bound at the silhouette.
MIN_COS_VIEW = 0.05


@dataclass(frozen=True)
class CameraView:
    """The real scene as the camera sees it, rows from the top (the photo's)."""

    pos_id: np.ndarray  # (H, W, 4) world position, object id (0: nothing; real ids 1..n)
    normal: np.ndarray  # (H, W, 3) facing the camera
    photo_rgb: np.ndarray  # (H, W, 3) linear radiance in the render's pinhole grid
    depth_m: np.ndarray  # (H, W) camera-space depth
    cos_view: np.ndarray  # (H, W) cosine between the normal and the way to the camera, at least MIN_COS_VIEW
    world_to_camera: np.ndarray
    K: np.ndarray
    real_ids: int
    cell_size_m: float

    @staticmethod
    def of(renderer, gbuffer_mu) -> "CameraView":
        import cv2

        camera = renderer.scene.camera
        # The G-buffer's rows are the photo's (the projection puts v = 0 at texture row 0).
        pos_id = gbuffer_mu.read("pos_id").astype(np.float64)
        normal = gbuffer_mu.read("normal")[..., :3].astype(np.float64)
        photo = np.asarray(renderer.scene.background_rgb, dtype=np.float32)
        if camera.has_distortion:  # the photo into the render's pinhole grid
            map_x, map_y = cv2.initUndistortRectifyMap(camera.K, camera.distortion, None, camera.K,
                                                       (camera.width, camera.height), cv2.CV_32FC1)
            photo = cv2.remap(photo, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        depth, cos_view = _depth_and_cos(pos_id[..., :3], normal, camera.world_to_camera)
        return CameraView(pos_id, normal, np.maximum(photo.astype(np.float64), 0.0), depth,
                          np.maximum(cos_view, MIN_COS_VIEW), np.asarray(camera.world_to_camera),
                          np.asarray(camera.K), len(renderer.real), float(renderer.grid.cell_size_m))

    @property
    def footprint_m(self) -> np.ndarray:
        """(H, W) a pixel's size on its surface."""
        return self.depth_m / (np.sqrt(self.K[0, 0] * self.K[1, 1]) * self.cos_view)

    @property
    def real(self) -> np.ndarray:
        ids = self.pos_id[..., 3]
        return (ids >= 1.0) & (ids <= self.real_ids + 0.25)

    def sees(self, pos_world: np.ndarray, ids: np.ndarray) -> np.ndarray:
        """(N,) whether the camera sees each of these points (world, object id)."""
        p = pos_world @ self.world_to_camera[:3, :3].T + self.world_to_camera[:3, 3]
        z = p[:, 2]
        ahead = z > 1e-6
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.rint(self.K[0, 0] * p[:, 0] / z + self.K[0, 2])
            v = np.rint(self.K[1, 1] * p[:, 1] / z + self.K[1, 2])
        h, w = self.real.shape
        inside = ahead & (u >= 0) & (u < w) & (v >= 0) & (v < h)
        col = np.where(inside, u, 0).astype(np.int64)
        row = np.where(inside, v, 0).astype(np.int64)
        shown = self.pos_id[row, col]
        near = np.linalg.norm(shown[:, :3] - pos_world, axis=1) <= np.maximum(self.cell_size_m,
                                                                              2.0 * self.footprint_m[row, col])
        return inside & (np.abs(shown[:, 3] - ids) < 0.25) & near


def _depth_and_cos(pos_world, normal, world_to_camera):
    rotation, t = world_to_camera[:3, :3], world_to_camera[:3, 3]
    depth = pos_world @ rotation[2] + t[2]
    centre = -rotation.T @ t
    to_camera = centre - pos_world
    distance = np.maximum(np.linalg.norm(to_camera, axis=-1), 1e-12)
    return depth, np.abs(np.einsum("...c,...c->...", normal, to_camera)) / distance


@contextmanager
def photo_rsm(rsm_pass, view: CameraView):
    """The photo's VPLs as a square RSM made by ``rsm_pass`` (one texel per real
    pixel, in row order), released after the block."""
    h, w = view.real.shape
    side = max(w, h)
    real = view.real.ravel()
    area = view.depth_m ** 2 / (view.K[0, 0] * view.K[1, 1] * view.cos_view)
    flux = np.pi * view.photo_rgb * area[..., None]
    layers = {name: np.zeros((side * side, 4), np.float32) for name in ("pos_id", "normal", "flux", "flux_in")}
    layers["pos_id"][: h * w][real] = view.pos_id.reshape(-1, 4)[real]
    layers["normal"][: h * w, :3][real] = view.normal.reshape(-1, 3)[real]
    layers["flux"][: h * w, :3][real] = flux.reshape(-1, 3)[real]
    targets = rsm_pass.make_targets(side, "dvct.photo")
    try:
        for name, data in layers.items():
            getattr(targets, name).write(np.ascontiguousarray(data).tobytes())
        yield targets
    finally:
        targets.release()


def copy_unseen(source, view: CameraView, target) -> None:
    """``source`` RSM into ``target`` (the same size) without the texels the camera sees."""
    n = source.resolution
    layers = {name: np.frombuffer(getattr(source, name).read(), np.float32).reshape(n * n, 4).copy()
              for name in ("pos_id", "normal", "flux", "flux_in")}
    used = layers["pos_id"][:, 3] > 0.0
    seen = np.zeros(n * n, bool)
    seen[used] = view.sees(layers["pos_id"][used, :3].astype(np.float64), layers["pos_id"][used, 3])
    layers["pos_id"][seen] = 0.0  # id 0: the injection skips the texel
    for name, data in layers.items():
        getattr(target, name).write(np.ascontiguousarray(data).tobytes())
