"""The renderer interface every method implements, and the frame they share.

A renderer is made once for a scene (``Renderer(scene, ctx)``: GPU set-up, the
photo rendered where the scene's photo is a render of its real scene, the
lights registered to the photo where the scene asks), then renders frames:

* :meth:`Renderer.render_frame` -- one composite; GPU milliseconds per stage;
* :meth:`Renderer.images` -- the frame's images (composite and Figure 1's panels);
* :meth:`Renderer.set_lights`, :meth:`Renderer.set_synthetic`,
  :meth:`Renderer.set_real_albedos` (both at once: :meth:`change_real_scene`)
  -- what callers change between frames;
* :meth:`Renderer.read` -- an intermediate image by name (:meth:`readable`);
* :meth:`Renderer.release` (or ``with``) -- frees its GL objects.

The frame, in order (``render_frame``; a method fills in the hooks)::

    gbuffer                 camera G-buffer of real + synthetic geometry
    begin_frame()           e.g. clear the injection atlas
    per light:
        rsm (rho, mu)       reflective shadow maps with and without O
        light_passes()      inject / shade / read back: the method's per-light work
    end_lights()            e.g. resolve + propagate, or sample VPLs + gather
    composite               photo + delta on real surfaces, O lit, photo elsewhere

Stages of ``timings.json`` (:data:`STAGES`) are fixed; a method's passes are
timed under one of them (docs/design.md has the table).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import time
from contextlib import contextmanager
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..gpu import camera as cam
from ..gpu.context import activate, check_gl_error, create_context, park, renderer_string
from ..gpu.geometry import upload
from ..gpu.lightview import light_view
from ..gpu.lpv import grid_for, scene_bounds
from ..gpu.passes.composite import CompositePass, CompositeVariant
from ..gpu.passes.gbuffer import GBufferPass
from ..gpu.passes.rsm import RSMPass, is_soft
from ..gpu.passes.shade import ShadePass, SoftBounds, soft_shading_bounds
from ..gpu.timing import StageTimer
from ..scene.model import Scene

STAGES = ("rsm", "inject", "propagate", "gbuffer", "composite")


@dataclass
class FrameImages:
    """Linear float32 (H, W, 3) images in the photo's pixel grid, row 0 = top."""

    background: np.ndarray
    composite: np.ndarray
    no_illumination: np.ndarray
    delta_only: np.ndarray
    mask: np.ndarray  # bool (H, W): pixels of O
    volume_dc: np.ndarray  # (z, y, x, 3) DC coefficient of the delta volume (zeros without one)


def in_context(method):
    """Run a renderer method with its context current: a process may hold several."""
    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        activate(self.ctx)
        return method(self, *args, **kwargs)
    return wrapper


class Renderer:
    """Owns the GL objects of one scene for one method; frames reuse them."""

    method: ClassVar[str]  # set by @register
    composite_variant: ClassVar[CompositeVariant]
    # False: an environment light becomes settings.environment_lights directional
    # lights (median cut) at set-up; True: the method reads scene.environment itself
    # (what split_environment leaves of it).
    reads_environment: ClassVar[bool] = False
    # True: the light side of a frame (each light's maps and the method's volumes:
    # light_side, end_light_side) depends only on the lights, the real scene and
    # O, and a frame after which only the camera changed reuses it (footage: a new
    # pose every frame), the same to the bit; each light keeps its shadow maps.
    keeps_light_side: ClassVar[bool] = False

    def split_environment(self, environment) -> tuple[list, object | None]:
        """(directional lights, the environment the method reads, or None): by
        default its median cut into ``environment_lights`` lights and nothing left."""
        return environment.point_lights(self.scene.settings.environment_lights), None

    @classmethod
    def environment_light_count(cls, settings) -> int:
        """At most how many lights :meth:`split_environment` makes (limits.py's estimate)."""
        return settings.environment_lights

    def __init__(self, scene: Scene, ctx=None):
        self._owns_context = ctx is None
        self.ctx = ctx or create_context()
        activate(self.ctx)
        self.renderer = renderer_string(self.ctx)
        self.gbuffer_pass = GBufferPass.shared(self.ctx)
        self.rsm_pass = RSMPass.shared(self.ctx)
        self.shade_pass = ShadePass.shared(self.ctx)
        self.composite_pass = CompositePass.shared(self.ctx)
        # The renderer's own copy: moving lights or O never changes the caller's scene.
        self.scene = copy.copy(scene)
        # The lights the method makes of an environment come after the scene's own
        # lights; set_lights keeps the two apart.
        self._point_light_count = len(scene.lights)
        if scene.environment is not None:
            from_environment, self.scene.environment = self.split_environment(scene.environment)
            self.scene.lights = list(scene.lights) + from_environment
        self.detail: dict = {}  # per-frame figures beyond the stages (a method's own)
        self._set_up()
        self.registration = self._prepare_photo()

    # -- set-up ---------------------------------------------------------------
    @in_context
    def _set_up(self) -> None:
        scene, ctx, s = self.scene, self.ctx, self.scene.settings
        self.grid = grid_for(scene)
        lo, hi = self.grid.origin_world, self.grid.max_world
        self.real = [upload(ctx, m, i + 1, False) for i, m in enumerate(scene.real)]
        # An object outside the volume has no delta to store: it takes no part.
        self.synthetic_inside = [m for m in scene.synthetic if _overlaps(m.bounds_world(), (lo, hi))]
        self.synthetic = [upload(ctx, m, len(self.real) + i + 1, True) for i, m in enumerate(self.synthetic_inside)]
        self.scene_lo, self.scene_hi = scene_bounds(scene)
        self.object_points_world = (np.concatenate([m.vertices_world for m in self.synthetic_inside])
                                    if self.synthetic_inside else None)
        self._soft_bounds_kept: dict = {}  # id(view) -> (view, clip_from_world, SoftBounds)
        self.views = self._views()
        size = (scene.camera.width, scene.camera.height)
        self.rsm_rho = self.rsm_pass.make_targets(s.rsm_resolution, "rho")
        self.rsm_mu = self.rsm_pass.make_targets(s.rsm_resolution, "mu")
        self._rsm_pair = (self.rsm_rho, self.rsm_mu)
        self._light_maps: list = []  # per light, keeps_light_side: (rho, mu) with their own depth
        self._light_side_current = False
        if self.keeps_light_side:
            for index in range(len(scene.lights)):
                self._maps_of_light(index)
        self.gbuffer = self.gbuffer_pass.make_targets(size, "rho")
        self.direct_tex, self.direct_fbo = self.shade_pass.make_target(size)
        self.direct_mu_tex, self.direct_mu_fbo = self.shade_pass.make_target(size, "direct_irradiance_mu")
        self.direct_pair_fbo = self.shade_pass.make_pair_target(self.direct_tex, self.direct_mu_tex)
        self.out_tex, self.out_fbo = self.composite_pass.make_target(size)
        self.background = ctx.texture(size, 3, np.ascontiguousarray(scene.background_rgb, dtype=np.float32).tobytes(),
                                      dtype="f4")
        self.background.label = "background"
        # Photo pixel -> G-buffer position (the lens model), for the composite and to_photo_grid.
        self.photo_remap = cam.undistort_remap(scene.camera)
        self.remap = ctx.texture(size, 2, self.photo_remap.tobytes(), dtype="f4")
        self.remap.label = "remap"
        self._set_camera_projection(scene.camera)
        self.set_up_method()
        self.static_ms = self._rebuild_static()
        check_gl_error(ctx, f"{self.method} set-up")

    def _set_camera_projection(self, camera) -> None:
        """The camera's depth range (the scene's, never cutting the volume about O) and view-projection."""
        self.z_near, self.z_far = cam.depth_range(camera, self.scene_lo, self.scene_hi,
                                                  (self.grid.origin_world, self.grid.max_world))
        self.clip_from_world = cam.clip_from_world(camera, self.z_near, self.z_far)

    def _views(self, lights=None) -> list:
        """The LightViews of the scene's lights (or of ``lights``)."""
        res = self.scene.settings.rsm_resolution
        return [light_view(light, self.grid.origin_world, self.grid.max_world, self.scene_lo, self.scene_hi, res)
                for light in (self.scene.lights if lights is None else lights)]

    def _prepare_photo(self) -> dict | None:
        """Render the photo where it is a render of the real scene; register the
        lights (and albedos) to it where the scene asks. Returns the
        registration's report, or None."""
        if self.scene.render_background:
            self._set_background(self.render_real_scene())
        s = self.scene.settings
        if s.light_registration == "off" and not self.scene.albedo_from_photo:
            return None
        from ..capture.registration import register_renderer

        return register_renderer(self, s.light_registration, self.scene.albedo_from_photo)

    def _set_background(self, background: np.ndarray) -> None:
        self.scene.background_rgb = background
        self.background.write(np.ascontiguousarray(background, dtype=np.float32).tobytes())

    @in_context
    def _rebuild_static(self) -> float:
        """Wall-clock milliseconds of :meth:`build_static` (one GL timer query
        cannot span that many passes reliably: its 32-bit result wraps at 4.29 s
        on some drivers)."""
        self.ctx.finish()
        start = time.perf_counter()
        self.build_static()
        self.ctx.finish()
        return (time.perf_counter() - start) * 1e3

    # -- what a method fills in -------------------------------------------------
    def set_up_method(self) -> None:
        """Make the method's own GL objects (after the common ones)."""

    def build_static(self) -> None:
        """Build what depends only on the real scene and the lights (called at
        set-up and whenever they change)."""

    def begin_frame(self, stage) -> None:
        """Before the lights of a frame."""

    def light_passes(self, stage, index: int, light, view) -> None:
        """One light's work after its RSMs (``self.rsm_rho``, ``self.rsm_mu``): by
        default its light side, then its camera side."""
        self.light_side(stage, index, light, view)
        self.camera_side(stage, index, light, view)

    def light_side(self, stage, index: int, light, view) -> None:
        """What of one light's work does not depend on the camera (e.g. injection)."""

    def camera_side(self, stage, index: int, light, view) -> None:
        """What of one light's work does (e.g. shading the G-buffer with its maps,
        which are in place: the colour targets only on a frame that made them)."""

    def end_lights(self, stage) -> None:
        """After every light, before the composite: the light side, then the camera side."""
        self.end_light_side(stage)
        self.end_camera_side(stage)

    def end_light_side(self, stage) -> None:
        """After every light, what does not depend on the camera (e.g. the volumes)."""

    def end_camera_side(self, stage) -> None:
        """After every light, what does (e.g. a gather at the G-buffer)."""

    def relight_real_scene(self, gbuffer_mu) -> None:
        """Prepare the delta's inputs at the real scene's own G-buffer (the
        delta-only panel: O not drawn, the surfaces it hid relit)."""

    def release_method(self) -> None:
        """Free the method's own GL objects."""

    def readable(self) -> dict:
        """{name: () -> array} of the intermediate images :meth:`read` offers."""
        return {
            "gbuffer.pos_id": lambda: self.gbuffer.read("pos_id"),
            "gbuffer.normal": lambda: self.gbuffer.read("normal"),
            "gbuffer.albedo": lambda: self.gbuffer.read("albedo"),
            "direct_irradiance": lambda: read_rgb(self.direct_tex),
            "direct_irradiance_mu": lambda: read_rgb(self.direct_mu_tex),
            "composite": lambda: read_rgb(self.out_tex),
        }

    def volume_dc(self) -> np.ndarray:
        n = self.grid.resolution
        return np.zeros((n, n, n, 3), np.float32)

    # -- per frame ------------------------------------------------------------
    @in_context
    def render_frame(self) -> dict[str, float]:
        """Render one composite; returns GPU milliseconds per stage (STAGES)."""
        stage = StageTimer(self.ctx)
        with stage("gbuffer"):
            self.gbuffer_pass.run(meshes=self.real + self.synthetic, clip_from_world=self.clip_from_world,
                                  camera_centre_world=self.scene.camera.centre_world, gbuffer=self.gbuffer)
        reuse = self.keeps_light_side and self._light_side_current
        if not reuse:
            self.begin_frame(stage)
        for index, (light, view) in enumerate(zip(self.scene.lights, self.views)):
            if self.keeps_light_side:
                self.rsm_rho, self.rsm_mu = self._maps_of_light(index)
            if reuse:
                self.camera_side(stage, index, light, view)
                continue
            with stage("rsm"):
                self.rsm_pass.run(meshes=self.real + self.synthetic, light=light, view=view, rsm=self.rsm_rho)
                self.rsm_pass.run(meshes=self.real, light=light, view=view, rsm=self.rsm_mu)
            self.light_passes(stage, index, light, view)
        self.rsm_rho, self.rsm_mu = self._rsm_pair  # what set-up and the panels draw into
        if not self.scene.lights:
            self._clear_direct(self.direct_fbo, self.direct_mu_fbo)
        if reuse:
            self.end_camera_side(stage)
        else:
            self.end_lights(stage)
        with stage("composite"):
            self.composite("composite", self.gbuffer)
        self._light_side_current = self.keeps_light_side
        timings = self.fold_stages(stage)
        check_gl_error(self.ctx, f"{self.method} frame")
        return timings

    def forget_light_side(self) -> None:
        """Make the next frame do its light side again, as if O had moved (the
        benchmarks time whole frames)."""
        self._light_side_current = False

    def _maps_of_light(self, index: int):
        """Light ``index``'s RSM pair: the shared colour targets, its own depth."""
        while len(self._light_maps) <= index:
            k = len(self._light_maps)
            self._light_maps.append(tuple(self.rsm_pass.make_targets_sharing_colour(rsm, f"{label}.light{k}")
                                          for rsm, label in zip(self._rsm_pair, ("rho", "mu"))))
        return self._light_maps[index]

    def fold_stages(self, stage: StageTimer) -> dict[str, float]:
        """The frame's milliseconds per stage of STAGES."""
        return stage.milliseconds(STAGES)

    def shade(self, light, view, gbuffer, rho: bool, mu: bool, clear: bool) -> None:
        """Shadow-mapped direct irradiance of ``gbuffer``'s pixels: with rho's map
        into ``direct_tex``, with mu's into ``direct_mu_tex`` (this light's RSMs
        must be in place)."""
        if rho and mu:
            self.shade_pass.run(gbuffer=gbuffer, light=light, view=view, shadow_map=self.rsm_rho.depth,
                                shadow_map_mu=self.rsm_mu.depth, exit_depth=self.rsm_rho.exit_depth,
                                exit_depth_mu=self.rsm_mu.exit_depth, irradiance=self.direct_pair_fbo, clear=clear,
                                soft_bounds=self._soft_bounds(light, view) if is_soft(light) else None)
            return
        if rho:
            self.shade_pass.run(gbuffer=gbuffer, light=light, view=view, shadow_map=self.rsm_rho.depth,
                                exit_depth=self.rsm_rho.exit_depth, irradiance=self.direct_fbo, clear=clear)
        if mu:
            self.shade_pass.run(gbuffer=gbuffer, light=light, view=view, shadow_map=self.rsm_mu.depth,
                                exit_depth=self.rsm_mu.exit_depth, irradiance=self.direct_mu_fbo, clear=clear)

    def _soft_bounds(self, light, view) -> SoftBounds:
        """Where O can change this soft light's paired shade, kept per view until
        the camera moves (O and the lights moving make new views)."""
        kept = self._soft_bounds_kept.get(id(view))
        if kept is None or kept[0] is not view or kept[1] is not self.clip_from_world:
            bounds = soft_shading_bounds(view, float(np.tan(np.radians(light.angular_radius_deg))),
                                         self.scene.settings.rsm_resolution, self.object_points_world,
                                         (self.scene_lo, self.scene_hi), self.clip_from_world, self.gbuffer.size)
            kept = self._soft_bounds_kept[id(view)] = (view, self.clip_from_world, bounds)
        return kept[2]

    def direct_light(self, gbuffer, rho_target=None, mu_target=None, lights=None) -> None:
        """Per light (the scene's, or ``lights``), the RSMs and the shadow-mapped
        direct irradiance of ``gbuffer``'s pixels: with rho's maps into
        ``rho_target``, with mu's into ``mu_target`` (framebuffers; None: not wanted).
        The scene's lights after a frame that kept their maps are shaded with
        those (the same depth maps; only depth is read here)."""
        scene_lights = lights is None or lights is self.scene.lights
        kept = scene_lights and self.keeps_light_side and self._light_side_current
        views = self.views if scene_lights else self._views(lights)
        lights = self.scene.lights if lights is None else lights
        for index, (light, view) in enumerate(zip(lights, views)):
            rsm_rho, rsm_mu = self._light_maps[index] if kept else self._rsm_pair
            for meshes, rsm, target in ((self.real + self.synthetic, rsm_rho, rho_target),
                                        (self.real, rsm_mu, mu_target)):
                if target is not None:
                    if not kept:
                        self.rsm_pass.run(meshes=meshes, light=light, view=view, rsm=rsm)
                    self.shade_pass.run(gbuffer=gbuffer, light=light, view=view, shadow_map=rsm.depth,
                                        exit_depth=rsm.exit_depth, irradiance=target, clear=index == 0)
        if not lights:
            self._clear_direct(*(t for t in (rho_target, mu_target) if t is not None))

    @staticmethod
    def _clear_direct(*targets) -> None:
        for fbo in targets:
            fbo.clear(0.0, 0.0, 0.0, 0.0)

    def composite_volumes(self) -> tuple:
        """(delta SHVolumes, LPV of mu) the composite reads; (None, None) without volumes."""
        return None, None

    def composite(self, panel: str, gbuffer) -> None:
        delta, lpv_mu = self.composite_volumes()
        self.composite_pass.run(background=self.background, gbuffer=gbuffer, direct_irradiance=self.direct_tex,
                                direct_irradiance_mu=self.direct_mu_tex, remap=self.remap, grid=self.grid,
                                delta=delta, lpv_mu=lpv_mu, settings=self.scene.settings, radiance=self.out_fbo,
                                variant=self.composite_variant, panel=panel)
        park(self.ctx)

    # -- images ---------------------------------------------------------------
    @in_context
    def images(self) -> FrameImages:
        """The frame's composite and the other panels of Figure 1 (after render_frame)."""
        composite = read_rgb(self.out_tex)
        self.composite("no_illumination", self.gbuffer)
        no_illumination = read_rgb(self.out_tex)
        mask = self.to_photo_grid(self.gbuffer.read("pos_id")[..., 3] > len(self.real) + 0.5)[0]
        with self._real_scene_gbuffer("mu") as gbuffer_mu:
            self.relight_real_scene(gbuffer_mu)
            self.composite("delta_only", gbuffer_mu)
            delta_only = read_rgb(self.out_tex)
        return FrameImages(np.asarray(self.scene.background_rgb, dtype=np.float32), composite, no_illumination,
                           delta_only, mask, self.volume_dc())

    @contextmanager
    def _real_scene_gbuffer(self, label: str):
        """A G-buffer of the real scene alone (O not drawn), for the duration."""
        gbuffer = self.gbuffer_pass.make_targets(self.gbuffer.size, label)
        try:
            self.gbuffer_pass.run(meshes=self.real, clip_from_world=self.clip_from_world,
                                  camera_centre_world=self.scene.camera.centre_world, gbuffer=gbuffer)
            yield gbuffer
        finally:
            park(self.ctx)
            gbuffer.release()

    @in_context
    def render_real_scene(self) -> np.ndarray:
        """(H, W, 3) the real scene alone, lit directly (mu's shadow maps), in the
        photo's grid: a synthetic photo (the demo's) and the registration's model."""
        with self._real_scene_gbuffer("mu") as gbuffer_mu:
            # the target the "render" panel reads
            self.direct_light(gbuffer_mu, mu_target=self.direct_fbo, lights=self.photo_lights())
            self.composite("render", gbuffer_mu)
        return read_rgb(self.out_tex)

    def photo_lights(self) -> list:
        """The lights a photo rendered of the real scene is lit by: the scene's."""
        return self.scene.lights

    @in_context
    def real_surfaces(self) -> tuple[np.ndarray, np.ndarray]:
        """In the photo's grid, with O absent: (H, W) int which real mesh each
        pixel shows (``scene.real`` index + 1, 0 = none) and (H, W, 3) its world
        position (0 where none)."""
        with self._real_scene_gbuffer("mu_ids") as gbuffer_mu:
            pos_id = gbuffer_mu.read("pos_id")
        ids_f, inside = self.to_photo_grid(pos_id[..., 3])
        ids = np.where(inside, np.rint(ids_f), 0).astype(np.int64)
        positions = self.to_photo_grid(pos_id[..., :3])[0].astype(np.float64)
        positions[ids == 0] = 0.0
        return ids, positions

    def to_photo_grid(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A G-buffer-grid image resampled (nearest) into the photo's pixel grid,
        through the lens model as the composite does; and (H, W) bool where the
        photo pixel falls inside the G-buffer (elsewhere the result is 0)."""
        h, w = image.shape[:2]
        remap = self.photo_remap
        i = np.floor(remap[..., 0] + 0.5).astype(np.int64)
        j = np.floor(remap[..., 1] + 0.5).astype(np.int64)
        inside = (i >= 0) & (i < w) & (j >= 0) & (j < h)
        out = np.zeros(remap.shape[:2] + image.shape[2:], dtype=image.dtype)
        out[inside] = image[j[inside], i[inside]]
        return out, inside

    @in_context
    def read(self, name: str) -> np.ndarray:
        """An intermediate image of the last frame, by name (see :meth:`readable`)."""
        readers = self.readable()
        if name not in readers:
            raise KeyError(f"{self.method} has no image {name!r} (it has {', '.join(readers)})")
        return readers[name]()

    # -- changes between frames -------------------------------------------------
    @in_context
    def set_camera(self, camera, background_rgb: np.ndarray | None = None) -> None:
        """A new camera (pose and/or intrinsics, same size) and its photo (linear
        (H, W, 3); None: the real scene rendered from the new camera, where the
        photo is a render of it). Only what depends on the camera changes: its
        view-projection and depth range, the lens remap where the intrinsics
        changed, the photo. The lights' maps, the volumes and the programs are
        world-space and stay (footage: one renderer, a new pose every frame)."""
        old = self.scene.camera
        if (camera.width, camera.height) != (old.width, old.height):
            raise ValueError(f"set_camera: the camera is {camera.width}x{camera.height}, "
                             f"the renderer's targets {old.width}x{old.height}")
        if background_rgb is None and not self.scene.render_background:
            raise ValueError("set_camera: a photo for the new camera is needed (the scene's photo is a file)")
        if background_rgb is not None and np.shape(background_rgb) != (old.height, old.width, 3):
            raise ValueError(f"set_camera: the photo is {np.shape(background_rgb)}, "
                             f"not ({old.height}, {old.width}, 3)")
        self.scene.camera = camera
        if not (np.array_equal(old.K, camera.K) and np.array_equal(old.distortion, camera.distortion)):
            self.photo_remap = cam.undistort_remap(camera)
            self.remap.write(self.photo_remap.tobytes())
        self._set_camera_projection(camera)
        self._set_background(self.render_real_scene() if background_rgb is None else background_rgb)

    def set_lights(self, lights, environment=None) -> None:
        """New lights (and, when given, a new environment light in place of the
        scene's): their views, the static part rebuilt, the photo re-rendered
        where it is a render of the real scene. A method that reads the
        environment itself is set up again for a new one (its surfels and
        prefiltered sky follow it); every method splits it anew
        (:meth:`split_environment`), and keeps the current split when none is given."""
        lights = list(lights)
        if environment is None:
            from_environment = self.scene.lights[self._point_light_count:]
        else:
            from_environment, remaining = self.split_environment(environment)
            if self.reads_environment:
                self._release_objects()
                self.scene.lights, self.scene.environment = lights + from_environment, remaining
                self._point_light_count = len(lights)
                self._set_up()
                if self.scene.render_background:
                    self._set_background(self.render_real_scene())
                return
        self._point_light_count = len(lights)
        self.change_real_scene(lights=lights + list(from_environment))

    @in_context
    def set_synthetic(self, synthetic) -> None:
        """New synthetic objects (O moved, added, removed): the volume follows O,
        so everything is set up again on the same context, and a photo that is a
        render of the real scene is rendered again (the lights' maps are fitted to
        the volume). Lights registered to a photo keep their registration."""
        self._release_objects()
        self.scene.synthetic = list(synthetic)
        self._set_up()
        if self.scene.render_background:
            self._set_background(self.render_real_scene())

    def set_real_albedos(self, albedos: dict[int, np.ndarray]) -> None:
        """New albedos of real meshes ({index into scene.real: RGB}); the static part rebuilt."""
        self.change_real_scene(albedos=albedos)

    @in_context
    def change_real_scene(self, lights=None, albedos: dict[int, np.ndarray] | None = None) -> None:
        """New lights and/or real albedos, then what depends on them rebuilt
        once: the static part, and the photo where it is a render of the real scene."""
        self._light_side_current = False
        if lights is not None:
            self.scene.lights = list(lights)
            self.views = self._views()
            self._soft_bounds_kept = {}
        if albedos:
            self.scene.real = [dataclasses.replace(m, albedo_rgb=np.asarray(albedos[i], dtype=np.float64))
                               if i in albedos else m for i, m in enumerate(self.scene.real)]
            for i, albedo in albedos.items():
                self.real[i].albedo_rgb = np.asarray(albedo, dtype=np.float64)
        self.static_ms = self._rebuild_static()
        if self.scene.render_background:
            self._set_background(self.render_real_scene())

    # -- release --------------------------------------------------------------
    def release(self) -> None:
        """Free the GL objects; the context too when this renderer made it."""
        if self._owns_context:
            self.ctx.release()
            return
        activate(self.ctx)
        self._release_objects()

    def _release_objects(self) -> None:
        park(self.ctx)
        self.release_method()
        for mesh in self.real + self.synthetic:
            mesh.release()
        for targets in (*self._rsm_pair, *(rsm for pair in self._light_maps for rsm in pair), self.gbuffer):
            targets.release()
        self._light_maps = []
        for obj in (self.direct_pair_fbo, self.direct_tex, self.direct_fbo, self.direct_mu_tex, self.direct_mu_fbo,
                    self.out_tex, self.out_fbo, self.background, self.remap):
            obj.release()

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def read_rgb(tex) -> np.ndarray:
    w, h = tex.size
    return np.frombuffer(tex.read(), dtype=np.float32).reshape(h, w, 4)[:, :, :3].copy()


def _overlaps(a, b) -> bool:
    return bool(np.all(a[0] <= b[1]) and np.all(b[0] <= a[1]))
