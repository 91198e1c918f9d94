"""What a scene will cost before anything is allocated, and a refusal when it
cannot fit (docs/performance.md, "Limits", has the formulas and the measured rates).

:func:`estimate` sums the common frame's GPU objects, host arrays and seconds
with the method's own, which each renderer declares beside its set-up
(``Renderer.cost`` -> :class:`MethodCost`, its parts' summed; tests/test_limits.py
holds the bytes to what is allocated). :func:`check_fits`, called by
``methods.open_renderer``, raises one InputError line, the estimate and the limit,
when a 2D target, a 3D texture or a storage buffer (the common ones, and the
method's :class:`GLNeed`) exceeds the GL implementation's limits, or the memory
needed exceeds ``MemAvailable`` (the GPU objects count too where the GL
implementation renders in host memory, as llvmpipe does; a GPU's own memory is
not queryable through core OpenGL). The seconds are a figure to report, not a
limit: per-item costs measured on llvmpipe on 2 cores.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable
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



@dataclass(frozen=True)
class GLNeed:
    """A size the GL implementation must hold: ``limit`` "2d" (a target's side in
    texels), "3d" (a 3D texture's edge) or "storage" (a storage block's bytes);
    ``message(limit)`` the refusal (after the scene's name) given the limit."""

    limit: str
    amount: int
    message: Callable[[int], str]


@dataclass(frozen=True)
class MethodCost:
    """What a method adds to the common frame (``Renderer.cost``, declared beside
    the method's set-up): GPU bytes by what holds them, the largest target it
    makes and frees again at set-up, host bytes, its seconds, and the GL sizes
    it needs."""

    gpu: dict[str, int] = field(default_factory=dict)
    largest_temporary: int = 0
    host: dict[str, int] = field(default_factory=dict)
    host_per_cell: int = 3 * F32  # without a volume, the panels' volume is zeros (RGB float32)
    per_texel_light_s: float = 0.0  # a frame's work per RSM texel and light beyond drawing the maps
    set_up_s: float = 0.0
    frame_s: float = 0.0
    gather_s: float = 0.0  # a frame's gather, done again for the delta-only panel
    outputs_s: float = 0.0
    delta_panel_relights: bool = True  # the delta-only panel draws every light's maps again
    needs: tuple[GLNeed, ...] = ()

    def __add__(self, other: "MethodCost") -> "MethodCost":
        """Two parts' costs together (a method holding both)."""
        return MethodCost(self.gpu | other.gpu, max(self.largest_temporary, other.largest_temporary),
                          self.host | other.host, max(self.host_per_cell, other.host_per_cell),
                          self.per_texel_light_s + other.per_texel_light_s, self.set_up_s + other.set_up_s,
                          self.frame_s + other.frame_s, self.gather_s + other.gather_s,
                          self.outputs_s + other.outputs_s, self.delta_panel_relights and other.delta_panel_relights,
                          self.needs + other.needs)


def method_cost(scene) -> MethodCost:
    from .methods.registry import get_method

    return get_method(scene.settings.method).renderer.cost(scene)


def atlas_pixels(lpv_resolution: int) -> tuple[int, int]:
    from .gpu.lpv import atlas_layout

    return atlas_layout(lpv_resolution)[1]


def mip_cells(n: int) -> int:
    """Cells of a cubic 3D texture of edge ``n`` with its whole mip chain."""
    return sum(max(1, n >> level) ** 3 for level in range(n.bit_length()))


def light_count(scene) -> int:
    """At most the lights a renderer of the scene's method draws (with those it
    makes of an environment light: Renderer.environment_light_count)."""
    from .methods.registry import get_method

    count = len(scene.lights)
    if getattr(scene, "environment", None) is not None:
        count += get_method(scene.settings.method).renderer.environment_light_count(scene.settings)
    return count


def coverage_bytes(scene) -> int:
    """O's coverage target (gpu/passes/coverage.py), where the renderer makes one."""
    from .gpu.passes import coverage
    from .methods.object_coverage import ObjectCoverage

    if not ObjectCoverage.wanted(scene.settings, scene.synthetic):
        return 0
    return coverage.coverage_bytes(scene.settings.coverage_samples, (scene.camera.width, scene.camera.height),
                                   gl_limits())


def gbuffer_bytes(scene) -> int:
    return scene.camera.width * scene.camera.height * (3 * RGBA32F + DEPTH)


def gpu_objects(scene, cost: MethodCost | None = None) -> dict[str, int]:
    """Bytes of every texture and buffer a renderer of ``scene`` holds, at the
    peak of a frame (the real scene's own G-buffer exists while the panels are drawn)."""
    from .methods.registry import get_method

    cost = method_cost(scene) if cost is None else cost
    s, cam = scene.settings, scene.camera
    pixels, texels = cam.width * cam.height, s.rsm_resolution ** 2
    meshes = sum(MESH_FACE * len(m.faces) + (0 if m.texture_rgb is None or m.uv is None else
                                             3 * F32 * m.texture_rgb.shape[0] * m.texture_rgb.shape[1])
                 for m in list(scene.real) + list(scene.synthetic))
    gbuffer = gbuffer_bytes(scene)
    # Each light's two depth maps and their exit depths, kept for frames after which only the camera moves.
    keeps = get_method(s.method).renderer.keeps_light_side
    kept_depths = 2 * texels * 2 * DEPTH * light_count(scene) if keeps else 0
    return {
        "meshes": meshes,
        "RSMs of rho and mu (one pair, reused by every light)": 2 * texels * RSM_TEXEL,
        "each light's shadow maps, kept": kept_depths,
        # G-buffer; direct irradiance of rho and mu and the composite; photo (RGB) and lens remap (RG)
        "camera targets": gbuffer + pixels * (3 * RGBA32F + 3 * F32 + 2 * F32),
        "O's coverage": coverage_bytes(scene),
        # Made and freed again, never two at once: the real scene's G-buffer while the panels
        # are drawn, or the method's largest set-up target.
        "the largest temporary target": max(gbuffer, cost.largest_temporary),
    } | cost.gpu


def host_arrays(scene, cost: MethodCost | None = None) -> dict[str, int]:
    cost = method_cost(scene) if cost is None else cost
    s, cam = scene.settings, scene.camera
    return {"GL context and programs": HOST_CONTEXT,
            "per camera pixel": HOST_PER_PIXEL * cam.width * cam.height,
            "per volume cell": cost.host_per_cell * s.lpv_resolution ** 3} | cost.host


def seconds(scene, cost: MethodCost | None = None) -> tuple[float, float, float]:
    """(set-up, one frame, a render's panels and files) in seconds, roughly, on llvmpipe."""
    cost = method_cost(scene) if cost is None else cost
    s, cam = scene.settings, scene.camera
    pixels, texels, lights = cam.width * cam.height, s.rsm_resolution ** 2, light_count(scene)
    direct_light = lights * (texels * S_PER_TEXEL_LIGHT + pixels * S_PER_PIXEL_LIGHT)  # every light's maps and shading
    per_texel = S_PER_TEXEL_LIGHT + cost.per_texel_light_s
    frame = pixels * S_PER_PIXEL + lights * (texels * per_texel + pixels * S_PER_PIXEL_LIGHT)
    static = S_SET_UP + cost.set_up_s
    if scene.render_background:  # the photo: the real scene lit directly, once
        static += direct_light / 2
    frame += cost.frame_s + cost.gather_s
    outputs = pixels * S_OUTPUT_PER_PIXEL + cost.outputs_s
    if cost.delta_panel_relights:  # the delta-only panel relights the real scene: every light's maps, the gather again
        outputs += direct_light + cost.gather_s
    return static, frame, outputs


def estimate(scene) -> Estimate:
    cost = method_cost(scene)
    return Estimate(gpu_objects(scene, cost), host_arrays(scene, cost), *seconds(scene, cost))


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
               "GL_MAX_SAMPLES", "GL_RENDERER")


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


def size_text(n: float) -> str:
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
    cost = method_cost(scene)
    needs = {kind: [n for n in cost.needs if n.limit == kind] for kind in ("2d", "3d", "storage")}
    side = _max_2d(limits)
    if side is not None:
        if max(cam.width, cam.height) > side:
            raise InputError(f"{where}camera {cam.width}x{cam.height}: a side beyond this GL implementation's "
                             f"largest 2D target, {side} pixels ({_which_2d(limits, side)})")
        if s.rsm_resolution > side:
            raise InputError(f"{where}settings.rsm_resolution = {s.rsm_resolution}: beyond this GL implementation's "
                             f"largest 2D target, {side} texels ({_which_2d(limits, side)})")
        _refuse_beyond(where, needs["2d"], side)
    max_3d = limits.get("GL_MAX_3D_TEXTURE_SIZE")
    if max_3d:
        _refuse_beyond(where, needs["3d"], int(max_3d))
    block = limits.get("GL_MAX_SHADER_STORAGE_BLOCK_SIZE")
    if block:
        _refuse_beyond(where, needs["storage"], int(block))
    result = Estimate(gpu_objects(scene, cost), host_arrays(scene, cost), *seconds(scene, cost))
    available = available_bytes() if available is None else available
    from .gpu.passes.coverage import is_software

    software = is_software(str(limits.get("GL_RENDERER", "")))
    needed = result.host_bytes + (result.gpu_bytes if software else 0)
    if available is not None and needed > available:
        renderer = str(limits.get("GL_RENDERER", "the driver")).split(" (")[0]
        gpu = f", GPU objects {size_text(result.gpu_bytes)} held in host memory by {renderer}" if software else ""
        raise InputError(f"{where}camera {cam.width}x{cam.height}, {s.method}, lpv_resolution {s.lpv_resolution}, "
                         f"rsm_resolution {s.rsm_resolution}, {light_count(scene)} light(s) need about "
                         f"{size_text(needed)} (arrays {size_text(result.host_bytes)}{gpu}), more than the "
                         f"{size_text(available)} this machine has available (MemAvailable); about "
                         f"{_duration(result.frame_s)} a frame")
    return result


def _refuse_beyond(where: str, needs: list[GLNeed], limit: int) -> None:
    for need in needs:
        if need.amount > limit:
            raise InputError(where + need.message(limit))


def _sides_2d(limits: dict) -> dict[str, int]:
    from .gpu.context import sides_2d

    return sides_2d(limits)


def _max_2d(limits: dict) -> int | None:
    return min(_sides_2d(limits).values(), default=None)


def _which_2d(limits: dict, side: int) -> str:
    return ", ".join(k for k, v in _sides_2d(limits).items() if v == side)


def storage_need(amount: int, what: str, hint: str = "") -> GLNeed:
    """A storage buffer a shader reads whole, which must fit one shader storage block."""
    return GLNeed("storage", amount, lambda block: f"{what} needs {size_text(amount)}, more than this GL "
                  f"implementation's GL_MAX_SHADER_STORAGE_BLOCK_SIZE, {size_text(block)}{hint}")


def volume_texture_need(lpv_resolution: int) -> GLNeed:
    """The volume's cells as a 3D texture."""
    return GLNeed("3d", lpv_resolution, lambda edge: f"settings.lpv_resolution = {lpv_resolution}: beyond this GL "
                  f"implementation's GL_MAX_3D_TEXTURE_SIZE, {edge}")
