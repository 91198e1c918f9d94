"""Camera G-buffer: world position and object id, normal facing the camera,
albedo (alpha 1 on O), for every pixel of the undistorted camera image."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import MeshPass, draw_meshes


@dataclass
class GBuffer:
    pos_id: object
    normal: object
    albedo: object
    depth: object
    fbo: object
    size: tuple[int, int]

    def read(self, name: str) -> np.ndarray:
        """(H, W, 4) float32 of ``pos_id``, ``normal`` or ``albedo``; row i is the image's row
        v = i, as in the photo (the projection, ``gpu/camera.py``, sends v = 0 to texture row 0)."""
        w, h = self.size
        return np.frombuffer(getattr(self, name).read(), dtype=np.float32).reshape(h, w, 4).copy()

    def release(self) -> None:
        for t in (self.fbo, self.pos_id, self.normal, self.albedo, self.depth):
            t.release()


class GBufferPass(MeshPass):
    name = program = "gbuffer"
    reads = {"meshes": "GPU meshes to draw (real, and O for rho)",
             "clip_from_world": "the camera's 4x4 view-projection",
             "camera_centre_world": "where normals are turned towards"}
    writes = {"gbuffer": "GBuffer (cleared first)"}

    def make_targets(self, size: tuple[int, int], label: str) -> GBuffer:
        import moderngl

        texs = [self.ctx.texture(size, 4, dtype="f4") for _ in range(3)]
        for name, tex in zip(("pos_id", "normal", "albedo"), texs):
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            tex.label = f"gbuffer.{label}.{name}"
        depth = self.ctx.depth_texture(size)
        fbo = self.ctx.framebuffer(color_attachments=texs, depth_attachment=depth)
        return GBuffer(*texs, depth, fbo, size)

    def run(self, *, meshes, clip_from_world, camera_centre_world, gbuffer: GBuffer) -> None:
        prog = self.prog
        gbuffer.fbo.use()
        gbuffer.fbo.viewport = (0, 0, *gbuffer.size)
        gbuffer.fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        prog["u_camera_centre_world"].value = tuple(float(c) for c in camera_centre_world)

        def ids(mesh):
            prog["u_object_id"].value = mesh.object_id
            prog["u_synthetic"].value = mesh.synthetic
        draw_meshes(self.ctx, prog, meshes, clip_from_world, ids)
