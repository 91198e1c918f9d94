"""What a scene will cost before anything is allocated, and a refusal when it
cannot fit.

:func:`estimate` counts, from the scene and its settings alone, the bytes of
every texture and buffer a renderer allocates (the formula mirrors the set-up
code: ``methods/base.py`` and each method's ``set_up_method``;
``tests/test_limits.py`` holds it to the objects actually made), the host
arrays beside them (per camera pixel, per volume cell and, for ``dir``, per
RSM texel and light, from what the frame and its output files make; measured peaks in
docs/performance.md, "Limits"), and a rough time for set-up, a frame and a
render's files.

:func:`check_fits` (called by ``methods.open_renderer``, so by every command)
raises one :class:`InputError` line, the estimate and the limit, when

* a camera side, an RSM or the injection atlas exceeds the GL
  implementation's 2D limits (``GL_MAX_TEXTURE_SIZE``, the viewport,
  renderbuffer and framebuffer sizes), the volume its ``GL_MAX_3D_TEXTURE_SIZE``,
  or a storage buffer (a volume's SH coefficients, the RSM texel list) its
  ``GL_MAX_SHADER_STORAGE_BLOCK_SIZE``;
* the memory needed exceeds what this machine has available (``MemAvailable``
  of /proc/meminfo): the host arrays, plus the GPU objects where the GL
  implementation renders in host memory (Mesa's llvmpipe, softpipe).

Memory a GPU has of its own is not queryable through core OpenGL; on a GPU
only the host part is checked, and the driver's own out-of-memory error
stands. The time is a figure to report, not a limit (a long render is
allowed): per-item costs measured on llvmpipe on 2 cores (a GPU is much
faster).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from .errors import InputError

F32 = 4
RGBA32F = 16  # bytes a texel of the rgba32f targets
DEPTH = 4  # bytes a depth texel (24-bit depth, stored in 32)
# An RSM texel: four rgba32f colours, the depth and the exit depth (gpu/passes/rsm.py).
RSM_TEXEL = 4 * RGBA32F + 2 * DEPTH
SH_CELL_FIELD = 3 * 16  # an SH field's cell: RGB x 4 coefficients, float32 (gpu/lpv.py: SHVolumes)
MESH_FACE = 3 * 8 * F32  # a triangle soup's face: 3 corners x (position, normal, uv) float32
DIR_VPL_SETS = 3  # gpu/passes/dir_gather.py: make_buffer holds this many sets of MAX_VPLS (methods/dir.py)

# Host bytes beside the GPU objects, at the peak of a render and its files
# (fitted to peak RSS measured on this machine, docs/performance.md "Limits",
# and rounded up by a quarter): per camera pixel the photo, the lens remap and
# its float64 grid, the panels read back, the mask's resampling and the files'
# encodings; per volume cell the opacity's float64 sums, the published volume
# read back for the overlay and its cell centres; per RSM texel and light,
# dir's texel pools (position, normal, flux in float64 and an area: 80 bytes,
# kept for every light until the VPLs are sampled, then joined into one copy).
HOST_PER_PIXEL = 150
HOST_PER_CELL = 200
HOST_PER_DIR_TEXEL_LIGHT = 176
HOST_CONTEXT = 128 * 2 ** 20  # a GL context, its compiled programs, the first frame's small arrays

# Rough costs on llvmpipe on this 2-core machine as it is used (shared: the
# stage tables of docs/performance.md and the renders of its "Limits"
# section, which ran at a load of 2-7), in seconds.
S_SET_UP = 1.0  # a context and its programs
S_PER_PIXEL = 120e-9  # G-buffer and composite (GPU), per camera pixel and frame
S_PER_PIXEL_LIGHT = 60e-9  # shadow-mapped shading of both maps, per pixel and light
S_PER_TEXEL_LIGHT = 100e-9  # both RSMs, per texel and light
S_PER_INJECTED_TEXEL = 50e-9  # compaction and injection of the delta, per texel and light (volume methods)
S_PER_STATIC_TEXEL = 500e-9  # set-up: mu's RSM and its whole field injected, per texel and light
S_PER_READ_BACK_TEXEL = 1.5e-6  # dir: the RSMs read back and pooled (NumPy), per texel and light
S_PER_CELL_STEP = 55e-9  # one propagation step of one field, per cell
S_PER_PIXEL_VPL = 2e-9  # dir's gather, per pixel and VPL
S_PER_GATHER_CONE_CELL = 20e-9  # dvct, per gather pixel, cone and volume edge cell (its march)
S_OUTPUT_PER_PIXEL = 3e-6  # a render's panels read back and its files encoded, per pixel
S_OUTPUT_PER_CELL = 3e-6  # the volume read back, its opacity and overlay, per cell (volume methods)

SOFTWARE_RENDERERS = ("llvmpipe", "softpipe", "swrast")
VOLUME_METHODS = ("dlpv", "dlpv_sm", "dvct")


@dataclass(frozen=True)
class Estimate:
    """What :func:`estimate` found: bytes by item and seconds."""

    gpu: dict[str, int] = field(default_factory=dict)  # texture and buffer bytes, by what holds them
    host: dict[str, int] = field(default_factory=dict)  # array bytes beside them, by what they are for
    set_up_s: float = 0.0
    frame_s: float = 0.0
    outputs_s: float = 0.0  # what a render adds after its frame: the panels read back, the files

    @property
    def render_s(self) -> float:
        """One render, set-up to files (``deltafield render``)."""
        return self.set_up_s + self.frame_s + self.outputs_s

    @property
    def gpu_bytes(self) -> int:
        return sum(self.gpu.values())

    @property
    def host_bytes(self) -> int:
        return sum(self.host.values())


def _mip_cells(n: int) -> int:
    """Cells of a cubic 3D texture of edge ``n`` with its whole mip chain."""
    return sum(max(1, n >> level) ** 3 for level in range(n.bit_length()))


def atlas_pixels(lpv_resolution: int) -> tuple[int, int]:
    from .gpu.lpv import atlas_layout

    return atlas_layout(lpv_resolution)[1]


def light_count(scene) -> int:
    """At most the lights a renderer of the scene's method draws (with those it
    makes of an environment light: Renderer.environment_light_count)."""
    from .methods.registry import get_method

    count = len(scene.lights)
    if getattr(scene, "environment", None) is not None:
        count += get_method(scene.settings.method).renderer.environment_light_count(scene.settings)
    return count


def gpu_objects(scene) -> dict[str, int]:
    """Bytes of every texture and buffer a renderer of ``scene`` holds, at the
    peak of a frame (the real scene's own G-buffer exists while the panels are drawn)."""
    from .gpu.passes.dir_gather import VPL_FLOATS
    from .methods.dir import MAX_VPLS
    from .gpu.passes.cone_pack import DELTA_PACKS, REAL_PACKS
    from .gpu.lpv import grid_for
    from .methods.dvct import SURFEL_RESOLUTION, gather_scale, second_bounce_surfel_side

    s, cam = scene.settings, scene.camera
    pixels, texels, n = cam.width * cam.height, s.rsm_resolution ** 2, s.lpv_resolution
    cells = n ** 3
    meshes = sum(MESH_FACE * len(m.faces) + (0 if m.texture_rgb is None or m.uv is None else
                                             3 * F32 * m.texture_rgb.shape[0] * m.texture_rgb.shape[1])
                 for m in list(scene.real) + list(scene.synthetic))
    gbuffer = pixels * (3 * RGBA32F + DEPTH)
    method = s.method
    environment = getattr(scene, "environment", None) is not None
    surfel_side = min(SURFEL_RESOLUTION, s.rsm_resolution)
    surfels = method == "dvct" and environment
    # dvct's second bounce, at set-up: its surfels (3 rgba32f maps), their RSM pair, a black environment texel
    bounce_side = second_bounce_surfel_side(s)
    second_bounce = (3 * bounce_side ** 2 * RGBA32F + 2 * bounce_side ** 2 * RSM_TEXEL + 3 * F32
                     if method == "dvct" and getattr(s, "dvct_real_radiance", "model") == "model"
                     and getattr(s, "dvct_real_bounces", 1) == 2 else 0)
    from .methods.registry import get_method

    # Each light's two depth maps and their exit depths, kept for frames after which only the camera moves.
    kept_depths = 2 * texels * 2 * DEPTH * light_count(scene) if get_method(method).renderer.keeps_light_side else 0
    parts = {
        "meshes": meshes,
        "RSMs of rho and mu (one pair, reused by every light)": 2 * texels * RSM_TEXEL,
        "each light's shadow maps, kept": kept_depths,
        # G-buffer; direct irradiance of rho and mu and the composite; photo (RGB) and lens remap (RG)
        "camera targets": gbuffer + pixels * (3 * RGBA32F + 3 * F32 + 2 * F32),
        # Made and freed again, never two at once: the real scene's G-buffer while the panels
        # are drawn; dvct's surfels (3 rgba32f maps) while the environment lights them; with
        # dvct_real_radiance = "photo", the photo's RSM, then a light's RSM without what the camera sees;
        # dvct's second bounce.
        "the largest temporary target": max(gbuffer, 3 * surfel_side ** 2 * RGBA32F if surfels else 0,
                                            _photo_rsms(scene), second_bounce),
    }
    if method == "dir":
        coverage = cells * F32 if getattr(s, "dir_visibility", "none") == "object" else 0
        parts["dir: VPLs (delta, blocked, object sets), gather, O's coverage"] = \
            DIR_VPL_SETS * MAX_VPLS * VPL_FLOATS * F32 + pixels * RGBA32F + coverage
    if method in VOLUME_METHODS:
        aw, ah = atlas_pixels(n)
        parts["injection: texel list and atlas"] = (8 * s.rsm_resolution + 16 + 4 * texels) + 6 * aw * ah * RGBA32F
    if method in ("dlpv", "dlpv_sm"):
        fields = 2 if method == "dlpv" and s.propagate_direct else 1
        # SHVolumes: injected, accumulation and its ping-pong buffers; rgba32f 3D textures per triple
        delta = 3 * cells * fields * SH_CELL_FIELD + 2 * 3 * cells * RGBA32F
        lpv_mu = 3 * cells * SH_CELL_FIELD + 3 * cells * RGBA32F
        opacity = cells * F32 if s.object_occlusion and scene.synthetic else 0
        parts["volumes: delta, LPV of mu, O's opacity"] = delta + lpv_mu + opacity
    if method == "dvct":
        mips = _mip_cells(n)
        emission = 3 * (3 * cells * SH_CELL_FIELD + 3 * cells * RGBA32F)  # real, delta, object (level 0)
        extinction = 2 * cells * F32  # real and O, one channel, level 0 (the packs have the mips)
        packs = (REAL_PACKS + DELTA_PACKS) * mips * RGBA32F  # what the cones read of them, mipmapped
        parts["dvct: emission and extinction volumes, their packs"] = emission + extinction + packs
        env_w, env_h = _environment_texels(scene)
        scale = gather_scale(scene, grid_for(scene))
        # scale > 1: the reduced-resolution target, and the list of the pixels the upsampling leaves unfilled
        low = 0 if scale == 1 else (-(-cam.width // scale) * -(-cam.height // scale) * RGBA32F
                                    + unfilled_list_bytes(pixels))
        surfel_rsms = 2 * surfel_side ** 2 * RSM_TEXEL if surfels else 0  # the environment's bounce
        parts["dvct: gather targets, environment"] = pixels * RGBA32F + low + env_w * env_h * 3 * F32 + surfel_rsms
    return parts


def unfilled_list_bytes(pixels: int) -> int:
    """dvct's list of the pixels its upsampling leaves to their own cones: room for every pixel."""
    from .gpu.passes.cone_gather import UNFILLED_HEADER

    return 4 * (UNFILLED_HEADER.size + pixels)


def _photo_rsms(scene) -> int:
    s, cam = scene.settings, scene.camera
    if s.method != "dvct" or getattr(s, "dvct_real_radiance", "model") != "photo":
        return 0
    return max(max(cam.width, cam.height) ** 2, s.rsm_resolution ** 2) * RSM_TEXEL


def _environment_texels(scene) -> tuple[int, int]:
    if getattr(scene, "environment", None) is None:
        return 1, 1
    from .scene.environment import PREFILTER_SIZE

    return PREFILTER_SIZE


def host_arrays(scene) -> dict[str, int]:
    s, cam = scene.settings, scene.camera
    parts = {"GL context and programs": HOST_CONTEXT,
             "per camera pixel": HOST_PER_PIXEL * cam.width * cam.height,
             # without a volume, the panels' volume is zeros (RGB float32) and nothing is drawn over it
             "per volume cell": (HOST_PER_CELL if s.method in VOLUME_METHODS else 3 * F32) * s.lpv_resolution ** 3}
    if s.method == "dir":
        parts["dir: texel pools of every light"] = HOST_PER_DIR_TEXEL_LIGHT * s.rsm_resolution ** 2 * light_count(scene)
    return parts


def seconds(scene) -> tuple[float, float, float]:
    """(set-up, one frame, a render's panels and files) in seconds, roughly, on llvmpipe."""
    s, cam = scene.settings, scene.camera
    pixels, texels, cells, lights = cam.width * cam.height, s.rsm_resolution ** 2, s.lpv_resolution ** 3, \
        light_count(scene)
    volume = s.method in VOLUME_METHODS
    per_texel = S_PER_TEXEL_LIGHT + (S_PER_INJECTED_TEXEL if volume else 0.0) + \
        (S_PER_READ_BACK_TEXEL if s.method == "dir" else 0.0)
    direct_light = lights * (texels * S_PER_TEXEL_LIGHT + pixels * S_PER_PIXEL_LIGHT)  # every light's maps and shading
    frame = pixels * S_PER_PIXEL + lights * (texels * per_texel + pixels * S_PER_PIXEL_LIGHT)
    static = S_SET_UP + (lights * texels * S_PER_STATIC_TEXEL if volume else 0.0)
    if scene.render_background:  # the photo: the real scene lit directly, once
        static += direct_light / 2
    if s.method in ("dlpv", "dlpv_sm"):
        fields = 2 if s.method == "dlpv" and s.propagate_direct else 1
        frame += cells * s.propagation_steps * fields * S_PER_CELL_STEP
        static += cells * s.propagation_steps * S_PER_CELL_STEP
    gather = 0.0
    if s.method == "dir":
        sets = 3 if getattr(s, "dir_visibility", "none") == "object" else 2  # delta, (blocked,) object
        gather = pixels * sets * s.dir_vpls * S_PER_PIXEL_VPL
    if s.method == "dvct":
        from .gpu.lpv import grid_for
        from .methods.dvct import gather_scale

        gather = pixels / gather_scale(scene, grid_for(scene)) ** 2 * s.dvct_cones * s.lpv_resolution * \
            S_PER_GATHER_CONE_CELL
    frame += gather
    outputs = pixels * S_OUTPUT_PER_PIXEL + (cells * S_OUTPUT_PER_CELL if volume else 0.0)
    if s.method != "dlpv":  # the delta-only panel relights the real scene: every light's maps, the gather again
        outputs += direct_light + gather
    return static, frame, outputs


def estimate(scene) -> Estimate:
    return Estimate(gpu_objects(scene), host_arrays(scene), *seconds(scene))


@lru_cache(maxsize=None)
def _probed_limits() -> tuple[tuple[str, object], ...]:
    """The GL limits of a throwaway context (the same driver every context of
    this process gets), read once."""
    from .gpu.context import create_context

    ctx = create_context()
    try:
        return tuple(_read_limits(ctx).items())
    finally:
        ctx.release()


_LIMIT_KEYS = ("GL_MAX_TEXTURE_SIZE", "GL_MAX_3D_TEXTURE_SIZE", "GL_MAX_VIEWPORT_DIMS", "GL_MAX_RENDERBUFFER_SIZE",
               "GL_MAX_FRAMEBUFFER_WIDTH", "GL_MAX_FRAMEBUFFER_HEIGHT", "GL_MAX_SHADER_STORAGE_BLOCK_SIZE",
               "GL_RENDERER")


def _read_limits(ctx) -> dict:
    info = ctx.info
    return {k: info[k] for k in _LIMIT_KEYS if k in info}


def gl_limits(ctx=None) -> dict:
    """The GL implementation's limits that bound a scene (``ctx``'s, or a
    throwaway context's when None)."""
    return _read_limits(ctx) if ctx is not None else dict(_probed_limits())


def available_bytes() -> int | None:
    """``MemAvailable`` of /proc/meminfo (None where there is none)."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def _size(n: float) -> str:
    for unit, scale in (("GiB", 2 ** 30), ("MiB", 2 ** 20), ("KiB", 2 ** 10)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{int(n)} B"


def _duration(s: float) -> str:
    if s < 10:
        return f"{s:.1f} s"
    return f"{s:.0f} s" if s < 120 else (f"{s / 60:.0f} min" if s < 7200 else f"{s / 3600:.1f} h")


def check_fits(scene, ctx=None, available: int | None = None) -> Estimate:
    """The scene's :class:`Estimate`; InputError (one line: what, the estimate,
    the limit) when it exceeds the GL limits or the memory available
    (``available`` bytes; default this machine's MemAvailable)."""
    s, cam = scene.settings, scene.camera
    where = f"{scene.source}: "
    limits = gl_limits(ctx)
    side = _max_2d(limits)
    if side is not None:
        if max(cam.width, cam.height) > side:
            raise InputError(f"{where}camera {cam.width}x{cam.height}: a side beyond this GL implementation's "
                             f"largest 2D target, {side} pixels ({_which_2d(limits, side)})")
        if s.rsm_resolution > side:
            raise InputError(f"{where}settings.rsm_resolution = {s.rsm_resolution}: beyond this GL implementation's "
                             f"largest 2D target, {side} texels ({_which_2d(limits, side)})")
        if s.method in VOLUME_METHODS and max(atlas_pixels(s.lpv_resolution)) > side:
            aw, ah = atlas_pixels(s.lpv_resolution)
            raise InputError(f"{where}settings.lpv_resolution = {s.lpv_resolution}: its injection atlas is {aw}x{ah}, "
                             f"beyond this GL implementation's largest 2D target, {side} texels")
    max_3d = limits.get("GL_MAX_3D_TEXTURE_SIZE")
    volume_texture = s.method in VOLUME_METHODS or getattr(s, "dir_visibility", "none") == "object"
    if max_3d and volume_texture and s.lpv_resolution > max_3d:
        raise InputError(f"{where}settings.lpv_resolution = {s.lpv_resolution}: beyond this GL implementation's "
                         f"GL_MAX_3D_TEXTURE_SIZE, {int(max_3d)}")
    block = limits.get("GL_MAX_SHADER_STORAGE_BLOCK_SIZE")
    if block:
        _check_storage_buffers(scene, int(block), where)
    result = estimate(scene)
    available = available_bytes() if available is None else available
    software = any(name in str(limits.get("GL_RENDERER", "")).lower() for name in SOFTWARE_RENDERERS)
    needed = result.host_bytes + (result.gpu_bytes if software else 0)
    if available is not None and needed > available:
        renderer = str(limits.get("GL_RENDERER", "the driver")).split(" (")[0]
        gpu = f", GPU objects {_size(result.gpu_bytes)} held in host memory by {renderer}" if software else ""
        raise InputError(f"{where}camera {cam.width}x{cam.height}, {s.method}, lpv_resolution {s.lpv_resolution}, "
                         f"rsm_resolution {s.rsm_resolution}, {light_count(scene)} light(s) need about "
                         f"{_size(needed)} (arrays {_size(result.host_bytes)}{gpu}), more than the {_size(available)} "
                         f"this machine has available (MemAvailable); about {_duration(result.frame_s)} a frame")
    return result


_2D_LIMITS = ("GL_MAX_TEXTURE_SIZE", "GL_MAX_RENDERBUFFER_SIZE", "GL_MAX_FRAMEBUFFER_WIDTH",
              "GL_MAX_FRAMEBUFFER_HEIGHT")


def _sides_2d(limits: dict) -> dict[str, int]:
    """The largest side each 2D limit allows (the viewport's: the smaller of its two)."""
    sides = {k: int(limits[k]) for k in _2D_LIMITS if limits.get(k)}
    if limits.get("GL_MAX_VIEWPORT_DIMS"):
        sides["GL_MAX_VIEWPORT_DIMS"] = min(int(v) for v in limits["GL_MAX_VIEWPORT_DIMS"])
    return sides


def _max_2d(limits: dict) -> int | None:
    return min(_sides_2d(limits).values(), default=None)


def _which_2d(limits: dict, side: int) -> str:
    return ", ".join(k for k, v in _sides_2d(limits).items() if v == side)


def _check_storage_buffers(scene, block: int, where: str) -> None:
    """A storage buffer a shader reads whole must fit one shader storage block."""
    s = scene.settings
    texel_list = 4 * s.rsm_resolution ** 2
    if s.method in VOLUME_METHODS and texel_list > block:
        raise InputError(f"{where}settings.rsm_resolution = {s.rsm_resolution}: its texel list needs "
                         f"{_size(texel_list)}, more than this GL implementation's GL_MAX_SHADER_STORAGE_BLOCK_SIZE, "
                         f"{_size(block)}")
    if s.method == "dvct":
        from .gpu.lpv import grid_for
        from .methods.dvct import gather_scale

        unfilled = unfilled_list_bytes(scene.camera.width * scene.camera.height)
        if gather_scale(scene, grid_for(scene)) > 1 and unfilled > block:
            raise InputError(f"{where}camera {scene.camera.width}x{scene.camera.height}: dvct's list of the pixels "
                             f"its upsampling leaves to their own cones needs {_size(unfilled)}, more than this GL "
                             f"implementation's GL_MAX_SHADER_STORAGE_BLOCK_SIZE, {_size(block)}: a smaller camera, "
                             "or settings.dvct_gather_scale = 1")
    if s.method not in VOLUME_METHODS:
        return
    fields = 2 if s.method == "dlpv" and s.propagate_direct else 1
    volume = s.lpv_resolution ** 3 * fields * SH_CELL_FIELD
    if volume > block:
        largest = math.ceil((block / (fields * SH_CELL_FIELD)) ** (1.0 / 3.0))
        while largest ** 3 * fields * SH_CELL_FIELD > block:  # the cube root's rounding
            largest -= 1
        raise InputError(f"{where}settings.lpv_resolution = {s.lpv_resolution}: the volume's SH storage buffers need "
                         f"{_size(volume)} each, more than this GL implementation's GL_MAX_SHADER_STORAGE_BLOCK_SIZE, "
                         f"{_size(block)}: at most lpv_resolution = {largest} with {s.method}"
                         f"{' and propagate_direct' if fields == 2 else ''} here")
