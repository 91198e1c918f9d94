"""Meshes on the GPU: triangle soups (position, shading normal, uv) per corner."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..scene.model import MeshInstance
from ..scene.normals import corner_normals, face_normals


@dataclass
class GPUMesh:
    name: str
    object_id: float  # 1..R real, R+1.. synthetic; 0 means "no geometry"
    synthetic: bool
    vbo: object
    vertex_count: int
    object_to_world: np.ndarray
    normal_to_world: np.ndarray
    albedo_rgb: np.ndarray
    texture: object | None
    vaos: dict  # program glo -> VAO

    def vao_for(self, ctx, prog):
        key = prog.glo
        if key not in self.vaos:
            self.vaos[key] = ctx.vertex_array(prog, [(self.vbo, "3f 3f 2f", "in_pos_obj", "in_normal_obj", "in_uv")],
                                              skip_errors=True)
        return self.vaos[key]

    def set_material_uniforms(self, prog, texture_unit: int) -> None:
        prog["u_object_to_world"].write(self.object_to_world.T.astype("f4").tobytes())
        if "u_normal_to_world" in prog:
            prog["u_normal_to_world"].write(self.normal_to_world.T.astype("f4").tobytes())
        if "u_albedo_rgb" in prog:
            prog["u_albedo_rgb"].value = tuple(float(c) for c in self.albedo_rgb)
        if "u_has_texture" in prog:
            prog["u_has_texture"].value = self.texture is not None
            if self.texture is not None:
                self.texture.use(texture_unit)
                prog["u_albedo_tex"].value = texture_unit

    def release(self) -> None:
        for vao in self.vaos.values():
            vao.release()
        self.vbo.release()
        if self.texture is not None:
            self.texture.release()


def triangle_soup(mesh: MeshInstance) -> np.ndarray:
    """Interleaved (pos_obj, normal_obj, uv) float32 per corner of each face with an
    area: the normal the mesh's ``normals`` mode gives the corner (``scene/normals.py``:
    "flat" the face's, "smooth" its vertex normal or the crease angle's)."""
    v = np.asarray(mesh.vertices_obj, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    _, keep = face_normals(v, f)
    tri, n, f = v[f][keep], corner_normals(mesh)[keep], f[keep]
    uv = np.zeros((len(f), 3, 2)) if mesh.uv is None else np.asarray(mesh.uv, dtype=np.float64)[f]
    data = np.concatenate([tri, n, uv], axis=2)
    return np.ascontiguousarray(data.reshape(-1, 8), dtype=np.float32)


def upload(ctx, mesh: MeshInstance, object_id: int, synthetic: bool) -> GPUMesh:
    import moderngl

    data = triangle_soup(mesh)
    vbo = ctx.buffer(data.tobytes())
    texture = None
    if mesh.texture_rgb is not None and mesh.uv is not None:
        img = np.ascontiguousarray(mesh.texture_rgb, dtype=np.float32)
        texture = ctx.texture((img.shape[1], img.shape[0]), 3, img.tobytes(), dtype="f4")
        texture.filter = (moderngl.LINEAR, moderngl.LINEAR)
    m = np.asarray(mesh.object_to_world, dtype=np.float64)
    normal_to_world = np.linalg.inv(m[:3, :3]).T
    return GPUMesh(
        name=mesh.name, object_id=float(object_id), synthetic=synthetic, vbo=vbo,
        vertex_count=len(data), object_to_world=m, normal_to_world=normal_to_world,
        albedo_rgb=np.asarray(mesh.albedo_rgb, dtype=np.float64), texture=texture, vaos={},
    )
