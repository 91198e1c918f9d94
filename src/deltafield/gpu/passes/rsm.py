"""Reflective shadow map of one light: per texel the surface it sees (world
position, object id), its normal facing the light, the flux it reflects and
the flux arriving there (W), and the depth (the shadow map); for a soft light
also the exit depth, the second surface along the texel's ray (where the light
leaves a closed blocker), which sets its penumbra (docs/radiometry.md, "Soft
lights")."""

from __future__ import annotations

from dataclasses import dataclass

from ...scene.model import DirectionalLight
from .. import programs
from ..lightview import LightView, set_light_uniforms
from .base import RenderPass, raw_depth_sampler


@dataclass
class RSMTargets:
    pos_id: object
    normal: object
    flux: object
    flux_in: object
    depth: object
    fbo: object
    resolution: int
    # The second surface's depth (window depth, 1 where there is none) and the
    # framebuffer drawing it: made with the depth, drawn for soft lights only.
    exit_depth: object
    exit_fbo: object
    owns_colour: bool = True  # False: the colour targets are another RSMTargets'

    def release(self) -> None:
        colour = (self.pos_id, self.normal, self.flux, self.flux_in) if self.owns_colour else ()
        for t in (self.fbo, *colour, self.depth, self.exit_fbo, self.exit_depth):
            t.release()


class RSMPass(RenderPass):
    name = "rsm"
    reads = {"meshes": "GPU meshes (real for mu; real and O for rho)", "light": "a DirectionalLight or SpotLight",
             "view": "its LightView"}
    writes = {"rsm": "RSMTargets (cleared first)"}

    def __init__(self, ctx):
        super().__init__(ctx)
        self.prog = programs.program(ctx, "rsm", ("vert", "frag"), vertex="mesh")
        self.exit_prog = programs.program(ctx, "rsm_exit", ("vert", "frag"), vertex="mesh")
        self.raw_depth = raw_depth_sampler(ctx)  # the exit pass peels the map's depth

    def make_targets(self, resolution: int, label: str) -> RSMTargets:
        import moderngl

        ctx = self.ctx
        size = (resolution, resolution)
        colour = [ctx.texture(size, 4, dtype="f4") for _ in range(4)]
        for tex in colour:
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        for obj, suffix in zip(colour, ("pos_id", "normal", "flux", "flux_in")):
            obj.label = f"rsm.{label}.{suffix}"
        return self._with_depth(colour, resolution, label, owns_colour=True)

    def make_targets_sharing_colour(self, targets: RSMTargets, label: str) -> RSMTargets:
        """RSM targets drawing into ``targets``' colour textures with a depth of their
        own: a light's shadow map kept past the next light's RSM (a texel's colour
        is needed only while its light injects)."""
        return self._with_depth([targets.pos_id, targets.normal, targets.flux, targets.flux_in], targets.resolution,
                                label, owns_colour=False)

    def _with_depth(self, colour: list, resolution: int, label: str, owns_colour: bool) -> RSMTargets:
        import moderngl

        depth = self.ctx.depth_texture((resolution, resolution))
        depth.compare_func = "<="
        depth.filter = (moderngl.LINEAR, moderngl.LINEAR)  # 2x2 PCF in hardware
        depth.repeat_x = depth.repeat_y = False
        depth.label = f"rsm.{label}.depth"
        fbo = self.ctx.framebuffer(color_attachments=colour, depth_attachment=depth)
        exit_depth = self.ctx.depth_texture((resolution, resolution))
        exit_depth.compare_func = ""
        exit_depth.filter = (moderngl.NEAREST, moderngl.NEAREST)
        exit_depth.repeat_x = exit_depth.repeat_y = False
        exit_depth.label = f"rsm.{label}.exit_depth"
        exit_fbo = self.ctx.framebuffer(depth_attachment=exit_depth)
        return RSMTargets(*colour, depth, fbo, resolution, exit_depth, exit_fbo, owns_colour)

    def run(self, *, meshes, light, view: LightView, rsm: RSMTargets) -> None:
        import moderngl

        ctx, prog = self.ctx, self.prog
        rsm.fbo.use()
        rsm.fbo.viewport = (0, 0, rsm.resolution, rsm.resolution)
        rsm.fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        ctx.enable_only(moderngl.DEPTH_TEST)
        prog["u_clip_from_world"].write(view.view_proj.T.astype("f4").tobytes())
        set_light_uniforms(prog, light)
        if isinstance(light, DirectionalLight):
            prog["u_texel_area_m2"].value = view.texel_area_m2
        else:
            prog["u_texel_tan_size"].value = view.texel_tan_size
            prog["u_light_basis"].write(view.basis.T.astype("f4").tobytes())
        for mesh in meshes:
            mesh.set_material_uniforms(prog, texture_unit=0)
            prog["u_object_id"].value = mesh.object_id
            mesh.vao_for(ctx, prog).render(moderngl.TRIANGLES)
        if is_soft(light):
            self._draw_exit(meshes, view, rsm)
        ctx.disable(moderngl.DEPTH_TEST)

    def _draw_exit(self, meshes, view: LightView, rsm: RSMTargets) -> None:
        """The exit depth: the meshes again, each fragment of another mesh than the
        map's first surface's, or no more than a texel's depth behind it,
        discarded (depth peeling, whatever the triangles' winding)."""
        import moderngl

        prog = self.exit_prog
        rsm.exit_fbo.use()
        rsm.exit_fbo.viewport = (0, 0, rsm.resolution, rsm.resolution)
        rsm.exit_fbo.clear(depth=1.0)
        rsm.depth.use(1)
        self.raw_depth.use(1)
        prog["u_front_depth"].value = 1
        rsm.pos_id.use(2)
        prog["u_front_pos_id"].value = 2
        # A texel's width of depth: the same surface again (a shared edge, a
        # duplicated face) is not a second one.
        prog["u_peel_depth"].value = float(view.texel_size_m / view.depth_span_m)
        prog["u_clip_from_world"].write(view.view_proj.T.astype("f4").tobytes())
        for mesh in meshes:
            mesh.set_material_uniforms(prog, texture_unit=0)
            prog["u_object_id"].value = mesh.object_id
            mesh.vao_for(self.ctx, prog).render(moderngl.TRIANGLES)
        self.raw_depth.clear(1)


def is_soft(light) -> bool:
    """A light drawn with soft shadows: a directional light with an angular radius."""
    return isinstance(light, DirectionalLight) and light.angular_radius_deg > 0.0
