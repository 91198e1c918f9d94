"""What every render pass is: a named unit that declares, in one place, what it
reads and what it writes (as Falcor's ``reflect()`` does), and takes exactly
those as keyword arguments of ``run``, so that a renderer's frame reads as a
list of passes wired by name.

``reads``, ``writes`` and ``options`` map each keyword of ``run`` to what it
is; a class whose ``run`` takes other keywords, or fewer, is an error when it
is defined. A pass holds compiled programs and small fixed buffers only, never
a scene's data: one instance per GL context serves every renderer on it
(:meth:`RenderPass.shared`).
"""

from __future__ import annotations

import inspect
from typing import ClassVar

from ..context import shared_objects


class RenderPass:
    name: ClassVar[str]
    reads: ClassVar[dict[str, str]] = {}
    writes: ClassVar[dict[str, str]] = {}
    options: ClassVar[dict[str, str]] = {}

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "name" not in cls.__dict__:  # a kind of pass (MeshPass), not a pass
            return
        if "run" not in cls.__dict__:
            raise TypeError(f"pass {cls.__name__} defines no run()")
        run = inspect.signature(cls.run)
        keywords = {p.name for p in run.parameters.values() if p.kind is inspect.Parameter.KEYWORD_ONLY}
        declared = set(cls.reads) | set(cls.writes) | set(cls.options)
        if keywords != declared or len(declared) != len(cls.reads) + len(cls.writes) + len(cls.options):
            raise TypeError(f"pass {cls.__name__}: run() takes {sorted(keywords)} but declares {sorted(declared)}")

    def __init__(self, ctx):
        self.ctx = ctx

    @classmethod
    def shared(cls, ctx) -> "RenderPass":
        """This pass on ``ctx``, compiled the first time it is asked for."""
        extra = shared_objects(ctx)
        key = f"deltafield.pass.{cls.__module__}.{cls.__qualname__}"
        if key not in extra:
            extra[key] = cls(ctx)
        return extra[key]


class MeshPass(RenderPass):
    """A pass that draws meshes with ``passes/<program>.frag.glsl`` after the shared
    ``mesh.vert.glsl`` (the G-buffer's, the coverage's)."""

    program: ClassVar[str]

    def __init__(self, ctx):
        super().__init__(ctx)
        from .. import programs

        self.prog = programs.program(ctx, self.program, ("vert", "frag"), vertex="mesh")


def bind_textures(prog, textures: dict, first_unit: int = 0) -> None:
    """Bind ``{sampler uniform: texture}`` to consecutive units; samplers the
    program does not use (optimised out in a variant) are skipped."""
    for unit, (name, tex) in enumerate(textures.items(), start=first_unit):
        if name in prog:
            tex.use(unit)
            prog[name].value = unit


def raw_depth_sampler(ctx):
    """A sampler reading a depth texture as a value (nearest, clamped), not compared:
    a soft light's blocker search, the exit pass's peel."""
    import moderngl

    return ctx.sampler(filter=(moderngl.NEAREST, moderngl.NEAREST), repeat_x=False, repeat_y=False, compare_func="")


def colour_target(ctx, size, label: str):
    """An rgba32f texture read with nearest sampling, and a framebuffer drawing into it."""
    import moderngl

    tex = ctx.texture(size, 4, dtype="f4")
    tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
    tex.label = label
    return tex, ctx.framebuffer(color_attachments=[tex])


def draw_meshes(ctx, prog, meshes, clip_from_world, per_mesh) -> None:
    """Draw ``meshes`` with ``prog`` into the framebuffer in use, depth-tested,
    seen through ``clip_from_world``: each with its material's uniforms and those
    ``per_mesh(mesh)`` sets (the G-buffer's and the coverage's mesh loop)."""
    import moderngl

    ctx.enable_only(moderngl.DEPTH_TEST)
    prog["u_clip_from_world"].write(clip_from_world.T.astype("f4").tobytes())
    for mesh in meshes:
        mesh.set_material_uniforms(prog, texture_unit=0)
        per_mesh(mesh)
        mesh.vao_for(ctx, prog).render(moderngl.TRIANGLES)
    ctx.disable(moderngl.DEPTH_TEST)
