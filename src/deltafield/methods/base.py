"""The renderer every method is (:class:`Renderer`) and the frame they share.

``Renderer(scene, ctx)`` sets up one scene's GL objects; ``render_frame``
renders a composite (GPU milliseconds per stage of :data:`STAGES`), ``images``
its other panels (``panels.py``); ``set_lights``, ``set_synthetic``,
``change_real_scene`` and ``set_camera`` change what callers change between
frames. A method fills in the hooks (each light's get its maps, ``LightMaps``)
and lists its parts (``part.py``) in ``self.parts``, whose steps the default
hooks call in order. docs/design.md §2 has the frame, §5 the hooks.
"""

from __future__ import annotations

import copy
import dataclasses
import time
from typing import ClassVar

import numpy as np

from ..gpu import camera as cam
from ..gpu.context import activate, check_gl_error, create_context, in_context, park, renderer_string
from ..gpu.geometry import upload
from ..gpu.lightview import light_view
from ..gpu.lpv import boxes_overlap, grid_for, scene_bounds
from ..gpu.passes.composite import CompositePass, CompositeVariant
from ..gpu.passes.gbuffer import GBufferPass
from ..gpu.passes.rsm import RSMPass
from ..gpu.passes.shade import ShadePass
from ..gpu.timing import StageTimer
from ..limits import MethodCost
from ..scene.model import Scene
from . import panels
from .direct_light import DirectLight
from .light_maps import LightMaps, ShadowMaps
from .object_coverage import ObjectCoverage
from .panels import FrameImages, read_rgb  # noqa: F401  (the frame's names, imported from here too)
from .photo import Photo, check_new_camera, register_to_photo

STAGES = ("rsm", "inject", "propagate", "gbuffer", "composite")


class Renderer:
    """Owns the GL objects of one scene for one method; frames reuse them."""

    method: str  # the registered name it was opened as (scene.settings.method)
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
    def cost(cls, scene) -> MethodCost:
        """What the method's own GL objects and passes add to the common frame
        (``limits.estimate``): its parts' costs summed, beside ``set_up_method``."""
        return MethodCost()

    @classmethod
    def environment_light_count(cls, settings) -> int:
        """At most how many lights :meth:`split_environment` makes (limits.py's estimate)."""
        return settings.environment_lights

    def __init__(self, scene: Scene, ctx=None):
        self.method = scene.settings.method
        self._owns_context = ctx is None
        self.ctx = ctx or create_context()
        activate(self.ctx)
        self.gl_renderer = renderer_string(self.ctx)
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
        self._render_photo()
        self.registration = register_to_photo(self)

    # -- set-up ---------------------------------------------------------------
    @in_context
    def _set_up(self) -> None:
        scene, ctx, s = self.scene, self.ctx, self.scene.settings
        # The one volume grid about O, which every light's maps are fitted to. A
        # multi-resolution volume (a clipmap of grids about O) replaces it here,
        # and each volume part takes its level's grid where it takes this one.
        self.grid = grid_for(scene)
        # Materials plug in with the meshes: each carries an albedo today, which the
        # RSMs and the G-buffer write and the composite reads; a per-object BRDF
        # uploaded here would be read there, and the G-buffer below would hold it.
        self.real = [upload(ctx, m, i + 1, False) for i, m in enumerate(scene.real)]
        # An object outside the volume has no delta to store: it takes no part.
        self.synthetic_inside = [m for m in scene.synthetic
                                 if boxes_overlap(m.bounds_world(), (self.grid.origin_world, self.grid.max_world))]
        self.synthetic = [upload(ctx, m, len(self.real) + i + 1, True) for i, m in enumerate(self.synthetic_inside)]
        self.scene_lo, self.scene_hi = scene_bounds(scene)
        self.object_points_world = (np.concatenate([m.vertices_world for m in self.synthetic_inside])
                                    if self.synthetic_inside else None)
        self.views = self._views()
        self._light_side_current = False
        # The frame's own parts: each light's maps; the camera's G-buffer, its pixels'
        # direct light (rho's and mu's, which the hooks shade into and the composite
        # reads), the photo and its lens, the composite's target.
        self.shadow_maps = ShadowMaps(self.rsm_pass, s.rsm_resolution,
                                      len(scene.lights) if self.keeps_light_side else 0)
        size = (scene.camera.width, scene.camera.height)
        self.gbuffer = self.gbuffer_pass.make_targets(size, "rho")
        # O's coverage of each pixel, for its antialiased edges (None: O's pixels whole).
        self.coverage = (ObjectCoverage(ctx, size, s.coverage_samples, self.object_points_world)
                         if ObjectCoverage.wanted(s, self.synthetic) else None)
        self.direct = DirectLight(ctx, size, s.rsm_resolution, self.object_points_world, (self.scene_lo, self.scene_hi))
        self.direct_tex, self.direct_fbo = self.direct.rho_tex, self.direct.rho_fbo
        self.direct_mu_tex, self.direct_mu_fbo = self.direct.mu_tex, self.direct.mu_fbo
        self.photo = Photo(ctx, scene.camera, scene.background_rgb)
        self.out_tex, self.out_fbo = self.composite_pass.make_target(size)
        self._set_camera_projection(scene.camera)
        self.parts: list = []  # the method's, in frame order (set_up_method makes them)
        self.set_up_method()
        self.static_ms = self._rebuild_static()
        check_gl_error(ctx, f"{self.method} set-up")

    def _set_camera_projection(self, camera) -> None:
        """The camera's depth range (the scene's, never cutting the volume about O) and view-projection."""
        self.z_near, self.z_far = cam.depth_range(camera, self.scene_lo, self.scene_hi,
                                                  (self.grid.origin_world, self.grid.max_world))
        self.clip_from_world = cam.clip_from_world(camera, self.z_near, self.z_far)
        if self.coverage is not None:
            self.coverage.place(self.clip_from_world)

    def _views(self, lights=None) -> list:
        """The LightViews of the scene's lights (or of ``lights``)."""
        res = self.scene.settings.rsm_resolution
        return [light_view(light, self.grid.origin_world, self.grid.max_world, self.scene_lo, self.scene_hi, res)
                for light in (self.scene.lights if lights is None else lights)]

    def _set_background(self, background: np.ndarray) -> None:
        self.scene.background_rgb = background
        self.photo.set_background(background)

    @property
    def photo_remap(self) -> np.ndarray:
        """(H, W, 2) float32: each photo pixel's position in the G-buffer (the lens model)."""
        return self.photo.remap_array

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
        """Make the method's own GL objects and parts (after the common ones)."""

    def build_static(self) -> None:
        """Build what depends only on the real scene and the lights (called at
        set-up and whenever they change; :meth:`real_scene_maps` draws its RSMs)."""

    def begin_frame(self, stage) -> None:
        """Before the lights of a frame that draws them: by default the parts'."""
        for part in self.parts:
            part.begin_frame(stage)

    def light_passes(self, stage, index: int, light, view, maps: LightMaps) -> None:
        """One light's work after its RSMs (``maps``, drawn): its light side, then its camera side."""
        self.light_side(stage, index, light, view, maps)
        self.camera_side(stage, index, light, view, maps)

    def light_side(self, stage, index: int, light, view, maps: LightMaps) -> None:
        """What of one light's work does not depend on the camera (e.g. injection): the parts'."""
        for part in self.parts:
            part.light_side(stage, maps)

    def camera_side(self, stage, index: int, light, view, maps: LightMaps) -> None:
        """What of one light's work does (e.g. shading the G-buffer with
        ``maps``: their colour targets hold this light's only on a frame that drew them)."""

    def end_lights(self, stage) -> None:
        """After every light, before the composite: the light side, then the camera side."""
        self.end_light_side(stage)
        self.end_camera_side(stage)

    def end_light_side(self, stage) -> None:
        """After every light, what does not depend on the camera (e.g. the volumes): the parts'."""
        for part in self.parts:
            part.end_light_side(stage)

    def end_camera_side(self, stage) -> None:
        """After every light, what does (e.g. a gather at the G-buffer)."""

    def relight_real_scene(self, gbuffer_mu) -> None:
        """Prepare the delta's inputs at the real scene's own G-buffer (the
        delta-only panel: O not drawn, the surfaces it hid relit)."""

    def release_method(self) -> None:
        """Free the method's own GL objects: by default its parts', the last first."""
        for part in reversed(self.parts):
            part.release()

    def readable(self) -> dict:
        """{name: () -> array} of the intermediate images :meth:`read` offers (the parts' after the frame's)."""
        readers = {
            "gbuffer.pos_id": lambda: self.gbuffer.read("pos_id"),
            "gbuffer.normal": lambda: self.gbuffer.read("normal"),
            "gbuffer.albedo": lambda: self.gbuffer.read("albedo"),
            "direct_irradiance": lambda: read_rgb(self.direct_tex),
            "direct_irradiance_mu": lambda: read_rgb(self.direct_mu_tex),
            "composite": lambda: read_rgb(self.out_tex),
        }
        for part in self.parts:
            readers |= part.readable()
        return readers

    def volume_dc(self) -> np.ndarray:
        n = self.grid.resolution
        return np.zeros((n, n, n, 3), np.float32)

    def composite_volumes(self) -> tuple:
        """(delta SHVolumes, LPV of mu) the composite reads; (None, None) without volumes."""
        return None, None

    def volume_lookup_offset_cells(self) -> float | None:
        """Where the composite's receivers read its volumes (None: it reads none)."""
        return None

    # -- per frame ------------------------------------------------------------
    @in_context
    def render_frame(self) -> dict[str, float]:
        """Render one composite; returns GPU milliseconds per stage (STAGES)."""
        stage = StageTimer(self.ctx)
        with stage("gbuffer"):
            self.gbuffer_pass.run(meshes=self.real + self.synthetic, clip_from_world=self.clip_from_world,
                                  camera_centre_world=self.scene.camera.centre_world, gbuffer=self.gbuffer)
            if self.coverage is not None:
                self.coverage.draw(self.real + self.synthetic, self.clip_from_world)
        reuse = self.keeps_light_side and self._light_side_current
        if not reuse:
            self.begin_frame(stage)
        for index, (light, view) in enumerate(zip(self.scene.lights, self.views)):
            maps = self.shadow_maps.of_light(index) if self.keeps_light_side else self.shadow_maps.scratch
            if reuse:
                self.camera_side(stage, index, light, view, maps)
                continue
            with stage("rsm"):
                self.shadow_maps.draw(maps, light, view, self.real, self.synthetic)
            self.light_passes(stage, index, light, view, maps)
        if not self.scene.lights:
            self.direct.clear(self.direct_fbo, self.direct_mu_fbo)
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

    def fold_stages(self, stage: StageTimer) -> dict[str, float]:
        """The frame's milliseconds per stage of STAGES."""
        return stage.milliseconds(STAGES)

    def real_scene_maps(self):
        """Each light's RSM of mu, drawn in turn into the scratch pair (what the static part injects)."""
        for light, view in zip(self.scene.lights, self.views):
            self.rsm_pass.run(meshes=self.real, light=light, view=view, rsm=self.shadow_maps.scratch.mu)
            yield self.shadow_maps.scratch.mu

    def shade(self, light, view, maps: LightMaps, gbuffer, rho: bool, mu: bool, clear: bool) -> None:
        """Shadow-mapped direct irradiance of ``gbuffer``'s pixels: with
        ``maps.rho`` into ``direct_tex``, with ``maps.mu`` into ``direct_mu_tex``."""
        self.direct.shade(light, view, maps, gbuffer, rho, mu, clear, self.clip_from_world)

    def direct_light(self, gbuffer, rho_target=None, mu_target=None, lights=None) -> None:
        """Per light (the scene's, or ``lights``) its RSMs and the shadow-mapped
        direct irradiance of ``gbuffer``'s pixels: rho's into ``rho_target``, mu's
        into ``mu_target`` (framebuffers; None: not wanted); after a frame that
        kept the scene's lights' maps, with those (:func:`panels.direct_light`)."""
        scene_lights = lights is None or lights is self.scene.lights
        panels.direct_light(self, gbuffer, rho_target, mu_target, self.scene.lights if lights is None else lights,
                            self.views if scene_lights else self._views(lights),
                            kept=scene_lights and self.keeps_light_side and self._light_side_current)

    def composite(self, panel: str, gbuffer) -> None:
        delta, lpv_mu = self.composite_volumes()
        self.composite_pass.run(background=self.photo.background, gbuffer=gbuffer, direct_irradiance=self.direct_tex,
                                direct_irradiance_mu=self.direct_mu_tex, remap=self.photo.remap, grid=self.grid,
                                coverage=self.coverage.target if self.coverage and gbuffer is self.gbuffer else None,
                                object_region=self.coverage.region if self.coverage else None,
                                delta=delta, lpv_mu=lpv_mu, lookup_offset_cells=self.volume_lookup_offset_cells(),
                                exposure=self.scene.settings.exposure, radiance=self.out_fbo,
                                variant=self.composite_variant, panel=panel)
        park(self.ctx)

    # -- images (panels.py) -----------------------------------------------------
    images = in_context(panels.images)
    _real_scene_gbuffer = panels.real_scene_gbuffer
    render_real_scene = in_context(panels.render_real_scene)
    real_surfaces = in_context(panels.real_surfaces)

    def photo_lights(self) -> list:
        """The lights a photo rendered of the real scene is lit by: the scene's."""
        return self.scene.lights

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
        check_new_camera(old, camera, background_rgb, self.scene.render_background)
        self.scene.camera = camera
        self.photo.set_lens(old, camera)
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
                self._point_light_count = len(lights)
                self._set_up_again(lights=lights + from_environment, environment=remaining)
                return
        self._point_light_count = len(lights)
        self.change_real_scene(lights=lights + list(from_environment))

    @in_context
    def set_synthetic(self, synthetic) -> None:
        """New synthetic objects (O moved, added, removed): the volume follows O,
        so everything is set up again on the same context, and a photo that is a
        render of the real scene is rendered again (the lights' maps are fitted to
        the volume). Lights registered to a photo keep their registration."""
        self._set_up_again(synthetic=list(synthetic))

    @in_context
    def _set_up_again(self, **scene_fields) -> None:
        """Everything set up again on the same context, with these fields of the
        scene changed, and the photo where it is a render of the real scene."""
        self._release_objects()
        for name, value in scene_fields.items():
            setattr(self.scene, name, value)
        self._set_up()
        self._render_photo()

    def _render_photo(self) -> None:
        """The photo rendered again, where it is a render of the real scene."""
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
            self.direct.forget_soft_bounds()
        if albedos:
            self.scene.real = [dataclasses.replace(m, albedo_rgb=np.asarray(albedos[i], dtype=np.float64))
                               if i in albedos else m for i, m in enumerate(self.scene.real)]
            for i, albedo in albedos.items():
                self.real[i].albedo_rgb = np.asarray(albedo, dtype=np.float64)
        self.static_ms = self._rebuild_static()
        self._render_photo()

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
        for part in (self.shadow_maps, self.gbuffer, self.coverage, self.direct, self.photo, self.out_tex, self.out_fbo):
            if part is not None:
                part.release()

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *exc) -> None:
        self.release()
