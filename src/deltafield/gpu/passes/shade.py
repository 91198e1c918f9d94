"""Direct light: the shadow-mapped irradiance (W/m^2) one light gives every
G-buffer pixel, summed over lights by additive blending."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import programs
from ..lightview import set_light_uniforms
from .base import RenderPass, colour_target, raw_depth_sampler
from .rsm import is_soft

# Shadow-map offsets in texels of the light's map (its world size near the scene).
NORMAL_OFFSET_TEXELS = 0.5
NORMAL_OFFSET_SLOPE_TEXELS = 1.0
DEPTH_BIAS_TEXELS = 2.0


# object_rect's answers without a footprint: no O in the map, and O anywhere.
NO_OBJECT_RECT = np.array([1e30, 1e30, -1e30, -1e30, 1e30])
ANYWHERE_RECT = np.array([-1e30, -1e30, 1e30, 1e30, -1e30])


def object_rect(view_proj: np.ndarray, points_world) -> np.ndarray:
    """(x min, y min, x max, y max, z min) in the map's window coordinates
    bounding ``points_world`` (N, 3), O's vertices, seen through
    ``view_proj``: every texel O covers lies within; empty for None,
    everything where a point lies behind a spot's eye (its projection would
    fold)."""
    if points_world is None or len(points_world) == 0:
        return NO_OBJECT_RECT
    view_proj = np.asarray(view_proj, dtype=np.float64)
    clip = np.asarray(points_world, dtype=np.float64) @ view_proj[:, :3].T + view_proj[:, 3]
    if np.any(clip[:, 3] <= 1e-9):
        return ANYWHERE_RECT
    window = clip[:, :3] / clip[:, 3:] * 0.5 + 0.5
    return np.concatenate([window[:, :2].min(axis=0), window[:, :2].max(axis=0), window[:, 2:].min(axis=0)])


def soft_region_px(view, rect, tan_radius: float, map_res: int, receiver_bounds_world, clip_from_world,
                   size) -> tuple[int, int, int, int] | None:
    """(x, y, width, height) in the target's pixels holding every receiver that
    the cone to a directional light's disc can carry to O's footprint ``rect``
    (object_rect) in its map, or None where that cannot be bounded (the whole
    target). The receivers lie in ``receiver_bounds_world`` and before the
    camera (``clip_from_world``); the cone's reach at window depth z is
    (z - O's nearest) span tan a + 2 texels (shade.frag.glsl). The region is
    the screen box of the column of map over O's footprint, widening with
    depth by that reach, cut by the receivers' box and the camera's frustum."""
    if receiver_bounds_world is None or clip_from_world is None:
        return None
    rect = np.asarray(rect, dtype=np.float64)
    if rect[0] > rect[2]:  # no O in this map
        return (0, 0, 0, 0)
    if not np.all(np.isfinite(rect)) or np.any(np.abs(rect) > 1e6):
        return None
    lo, hi = (np.asarray(b, dtype=np.float64) for b in receiver_bounds_world)
    view_proj = np.asarray(view.view_proj, dtype=np.float64)
    clip = np.asarray(clip_from_world, dtype=np.float64)
    map_size_m = view.texel_size_m * map_res
    # The cone's reach grows with the receiver's window depth z below O's
    # nearest point z_o: u within rect +- (k (z - z_o) + c). The shader tests
    # its lookup point, up to 1.5 texels of width off the pixel's surface and
    # from 3.5 texels of depth nearer the light to 1.5 deeper; the column starts
    # 8 texels of depth above z_o, where k (z - z_o) is negative. So c: the
    # shader's two texels of width, two more, and k times ten texels of depth;
    # and a pixel more on screen.
    texel_depth = view.texel_size_m / max(view.depth_span_m, 1e-30)  # a texel's width in window depth
    k = view.depth_span_m * tan_radius / map_size_m
    c = k * 10.0 * texel_depth + 4.0 / map_res
    depth_row, depth_at = 0.5 * view_proj[2, :3], 0.5 + 0.5 * view_proj[2, 3]  # orthographic: w = 1
    # Half-spaces a . (x, y, z) <= b of world space.
    rows, limits = [], []
    for axis in (0, 1):  # the column: window coordinate u = 0.5 (VP x)_axis + 0.5
        u_row, u_at = 0.5 * view_proj[axis, :3], 0.5 + 0.5 * view_proj[axis, 3]
        # u - k (z - z_o) <= hi + c and -u - k (z - z_o) <= -lo + c
        rows += [u_row - k * depth_row, -u_row - k * depth_row]
        limits += [rect[2 + axis] + c - u_at + k * (depth_at - rect[4]),
                   -rect[axis] + c + u_at + k * (depth_at - rect[4])]
    # Receivers nearer the light than O's nearest point: no ray from them to the
    # disc reaches O (the shader's own test, with its margin and two texels' more).
    rows.append(-depth_row)
    limits.append(-(rect[4] - 8.0 * texel_depth) + depth_at)
    for axis in range(3):  # the receivers' box
        e = np.eye(3)[axis]
        rows += [e, -e]
        limits += [hi[axis], -lo[axis]]
    for axis in range(3):  # the frustum: -w <= clip_axis <= w
        rows += [clip[axis, :3] - clip[3, :3], -clip[axis, :3] - clip[3, :3]]
        limits += [clip[3, 3] - clip[axis, 3], clip[3, 3] + clip[axis, 3]]
    vertices = _polytope_vertices(np.array(rows), np.array(limits))
    if len(vertices) == 0:
        return (0, 0, 0, 0)
    on_screen = np.concatenate([vertices, np.ones((len(vertices), 1))], axis=1) @ clip.T
    if np.any(on_screen[:, 3] <= 1e-12):
        return None
    px = (on_screen[:, :2] / on_screen[:, 3:] * 0.5 + 0.5) * np.asarray(size, dtype=np.float64)
    x0, y0 = np.floor(px.min(axis=0)) - 1.0
    x1, y1 = np.ceil(px.max(axis=0)) + 1.0
    x0, x1 = int(np.clip(x0, 0, size[0])), int(np.clip(x1, 0, size[0]))
    y0, y1 = int(np.clip(y0, 0, size[1])), int(np.clip(y1, 0, size[1]))
    return (x0, y0, max(x1 - x0, 0), max(y1 - y0, 0))


def _polytope_vertices(rows: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """(V, 3) the vertices of {x : rows x <= limits} (bounded), from every
    three planes that meet in a point inside all the others."""
    from itertools import combinations

    trios = np.array(list(combinations(range(len(rows)), 3)))
    a, b = rows[trios], limits[trios]
    norms = np.prod(np.linalg.norm(a, axis=2), axis=1)
    regular = np.abs(np.linalg.det(a)) > 1e-12 * np.maximum(norms, 1.0)
    x = np.linalg.solve(a[regular], b[regular][..., None])[..., 0]
    slack = 1e-9 * max(1.0, float(np.max(np.abs(limits)))) * (1.0 + np.linalg.norm(rows, axis=1))
    inside = np.all(x @ rows.T <= limits + slack, axis=1)
    return x[inside]


def complement_px(region, size) -> list[tuple[int, int, int, int]]:
    """The target's pixels outside ``region`` (x, y, width, height) as at most four boxes."""
    x, y, w, h = region
    width, height = size
    if w <= 0 or h <= 0:
        return [(0, 0, width, height)]
    boxes = [(0, 0, width, y), (0, y + h, width, height - y - h), (0, y, x, h), (x + w, y, width - x - w, h)]
    return [b for b in boxes if b[2] > 0 and b[3] > 0]


@dataclass(frozen=True)
class SoftBounds:
    """Where O can change a soft light's paired shade: ``object_rect`` (object_rect's
    five numbers, for the shader) and ``region_px`` (soft_region_px's box, None: the
    whole target)."""

    object_rect: np.ndarray
    region_px: tuple[int, int, int, int] | None


# O anywhere: every receiver takes the soft test (exact, and slow).
EVERYWHERE = SoftBounds(ANYWHERE_RECT, None)


def soft_shading_bounds(view, tan_radius: float, map_res: int, object_points_world, receiver_bounds_world,
                        clip_from_world, size) -> SoftBounds:
    """The SoftBounds of a light's view: set-up work, done again when O, the
    lights or the camera change (methods/base.py keeps them)."""
    rect = object_rect(view.view_proj, object_points_world)
    return SoftBounds(rect, soft_region_px(view, rect, tan_radius, map_res, receiver_bounds_world, clip_from_world,
                                           size))


class ShadePass(RenderPass):
    name = "shade"
    reads = {"gbuffer": "GBuffer of the receivers", "light": "the light", "view": "its LightView",
             "shadow_map": "its RSM depth (rho's: O casts; mu's: the real scene alone)",
             "shadow_map_mu": "mu's RSM depth as well, or None: then both at once, rho's into the first "
                              "target and mu's into the second",
             "exit_depth": "a soft light's: its RSM's exit depth (rsm.py); None for a hard light",
             "exit_depth_mu": "with shadow_map_mu, a soft light's: mu's exit depth",
             "soft_bounds": "with shadow_map_mu, a soft light's SoftBounds (soft_shading_bounds): where O "
                            "can shade nothing, rho and mu take the plain test, one and the same, and the soft "
                            "test is drawn only within the screen box of the receivers O can shade; None: "
                            "EVERYWHERE"}
    writes = {"irradiance": "framebuffer of an rgba32f target (two with shadow_map_mu), added to"}
    options = {"clear": "clear the target first (the first light)"}

    def __init__(self, ctx):
        super().__init__(ctx)
        # The hard test, and the soft one for a light with an angular radius (its own
        # variant); each with one map, or rho's and mu's at once.
        self.programs = {(soft, pair): programs.program(ctx, "shade", ("vert", "frag"),
                                                        {"SOFT_SHADOWS": int(soft), "SHADE_PAIR": int(pair)},
                                                        vertex="fullscreen")
                         for soft in (False, True) for pair in (False, True)}
        self.vaos = {key: ctx.vertex_array(prog, []) for key, prog in self.programs.items()}
        self.raw_depth = raw_depth_sampler(ctx)  # a soft light's blocker search

    def make_target(self, size, label: str = "direct_irradiance"):
        return colour_target(self.ctx, size, label)

    def make_pair_target(self, rho_tex, mu_tex):
        """A framebuffer drawing into rho's and mu's direct-irradiance targets at once."""
        return self.ctx.framebuffer(color_attachments=[rho_tex, mu_tex])

    def run(self, *, gbuffer, light, view, shadow_map, irradiance, clear: bool, shadow_map_mu=None,
            exit_depth=None, exit_depth_mu=None, soft_bounds: SoftBounds | None = None) -> None:
        import moderngl

        soft = is_soft(light)
        pair = shadow_map_mu is not None
        if soft and (exit_depth is None or (pair and exit_depth_mu is None)):
            raise ValueError("a soft light's shade needs its maps' exit depths")
        irradiance.use()
        irradiance.viewport = (0, 0, *gbuffer.size)
        if clear:
            irradiance.clear(0.0, 0.0, 0.0, 0.0)
        self.ctx.enable_only(moderngl.BLEND)
        self.ctx.blend_func = moderngl.ONE, moderngl.ONE
        if soft and pair:
            # The soft test only where O can change it (the shader's own test,
            # bounded on screen); elsewhere rho's and mu's visibility are one and
            # the plain test, which the hard variant draws to the bit as the soft
            # one would there.
            bounds = soft_bounds or EVERYWHERE
            rect, region = bounds.object_rect, bounds.region_px
            if region is None or region[2] > 0 and region[3] > 0:
                self._draw((True, True), gbuffer, light, view, shadow_map, shadow_map_mu, exit_depth,
                           exit_depth_mu, rect, [region] if region is not None else [None])
            outside = [] if region is None else complement_px(region, gbuffer.size)
            if outside:
                self._draw((False, True), gbuffer, light, view, shadow_map, shadow_map_mu, None, None, rect, outside)
        else:
            self._draw((soft, pair), gbuffer, light, view, shadow_map, shadow_map_mu, exit_depth, exit_depth_mu,
                       None, [None])
        self.ctx.scissor = None
        self.ctx.disable(moderngl.BLEND)

    def _draw(self, key, gbuffer, light, view, shadow_map, shadow_map_mu, exit_depth, exit_depth_mu, rect,
              scissors) -> None:
        """Variant ``key`` = (soft, pair) drawn once per scissor box (None: the whole target)."""
        import moderngl

        soft, pair = key
        prog = self.programs[key]
        gbuffer.pos_id.use(0)
        gbuffer.normal.use(1)
        shadow_map.use(2)
        prog["u_pos_id"].value = 0
        prog["u_normal"].value = 1
        prog["u_shadow_map"].value = 2
        if pair:
            shadow_map_mu.use(4)
            prog["u_shadow_map_mu"].value = 4
        prog["u_light_view_proj"].write(view.view_proj.T.astype("f4").tobytes())
        set_light_uniforms(prog, light)
        # Half a texel along the normal, growing to one and a half towards
        # grazing light, and two towards the light clear a flat-shaded surface's
        # own depth (no acne on the demo sphere from 10 to 60 degrees elevation,
        # tests/test_frame.py) while keeping the contact shadows that larger
        # offsets erase (docs/evaluation.md: direct delta within 0.05-0.09 of
        # the path tracer's).
        prog["u_normal_offset_m"].value = NORMAL_OFFSET_TEXELS * view.texel_size_m
        prog["u_normal_offset_slope_m"].value = NORMAL_OFFSET_SLOPE_TEXELS * view.texel_size_m
        prog["u_depth_bias_m"].value = DEPTH_BIAS_TEXELS * view.texel_size_m
        if soft:
            prog["u_tan_radius"].value = float(np.tan(np.radians(light.angular_radius_deg)))
            shadow_map.use(3)
            self.raw_depth.use(3)
            prog["u_depth_raw"].value = 3
            exit_depth.use(6)
            prog["u_exit_raw"].value = 6
            if pair:
                prog["u_object_rect"].value = tuple(float(v) for v in rect[:4])
                prog["u_object_depth"].value = float(rect[4])
                shadow_map_mu.use(5)
                self.raw_depth.use(5)
                prog["u_depth_raw_mu"].value = 5
                exit_depth_mu.use(7)
                prog["u_exit_raw_mu"].value = 7
            prog["u_depth_span_m"].value = float(view.depth_span_m)
            prog["u_map_size_m"].value = float(view.texel_size_m * shadow_map.size[0])
            prog["u_light_basis"].write(view.basis.T.astype("f4").tobytes())  # as rsm.py: rows -> GLSL rows
        for box in scissors:
            self.ctx.scissor = box
            self.vaos[key].render(moderngl.TRIANGLES, vertices=3)
        if soft:
            for unit in (3, 5) if pair else (3,):
                self.raw_depth.clear(unit)
