"""Resource estimates and refusals (limits.py): the estimate against the GL
objects a renderer really allocates, each refusal's one line, and that normal
scenes pass."""

from __future__ import annotations

import re

import moderngl
import pytest

from deltafield import limits
from deltafield.errors import InputError
from deltafield.methods import all_methods, open_renderer
from helpers import TINY, demo, tiny_demo, write_toml

BYTES = {"f1": 1, "u1": 1, "i1": 1, "f2": 2, "u2": 2, "i2": 2, "f4": 4, "u4": 4, "i4": 4}


class Allocations:
    """Bytes of the textures and buffers made through moderngl while installed
    (as GL sizes them: texels x components x component bytes, a built mip
    chain included), live now and at the peak."""

    def __init__(self, monkeypatch):
        self.live: dict[int, int] = {}
        self.now = self.peak = 0
        made = {name: getattr(moderngl.Context, name)
                for name in ("texture", "texture3d", "depth_texture", "buffer", "renderbuffer", "depth_renderbuffer")}

        def texture(ctx, size, components, data=None, *args, dtype="f1", **kw):
            return self._add(made["texture"](ctx, size, components, data, *args, dtype=dtype, **kw),
                             size[0] * size[1] * components * BYTES[dtype])

        def texture3d(ctx, size, components, data=None, *args, dtype="f1", **kw):
            return self._add(made["texture3d"](ctx, size, components, data, *args, dtype=dtype, **kw),
                             size[0] * size[1] * size[2] * components * BYTES[dtype])

        def depth_texture(ctx, size, *args, **kw):
            return self._add(made["depth_texture"](ctx, size, *args, **kw), size[0] * size[1] * 4)

        def buffer(ctx, data=None, *, reserve=0, **kw):
            obj = made["buffer"](ctx, data, reserve=reserve, **kw)
            return self._add(obj, obj.size)

        def renderbuffer(ctx, size, components=4, samples=0, dtype="f1"):
            return self._add(made["renderbuffer"](ctx, size, components, samples=samples, dtype=dtype),
                             size[0] * size[1] * components * BYTES[dtype] * max(1, samples))

        def depth_renderbuffer(ctx, size, samples=0):
            return self._add(made["depth_renderbuffer"](ctx, size, samples=samples),
                             size[0] * size[1] * 4 * max(1, samples))

        for name, wrapper in (("texture", texture), ("texture3d", texture3d), ("depth_texture", depth_texture),
                              ("buffer", buffer), ("renderbuffer", renderbuffer),
                              ("depth_renderbuffer", depth_renderbuffer)):
            monkeypatch.setattr(moderngl.Context, name, wrapper)
        for cls in (moderngl.Texture, moderngl.Texture3D, moderngl.Buffer, moderngl.Renderbuffer):
            def release(obj, _release=cls.release):
                self.now -= self.live.pop(id(obj), 0)
                _release(obj)
            monkeypatch.setattr(cls, "release", release)
        build = moderngl.Texture3D.build_mipmaps

        def build_mipmaps(tex, *args, **kw):
            n = tex.size[0]
            chain = sum(max(1, n >> level) ** 3 for level in range(1, n.bit_length()))
            self._add(tex, chain * tex.components * 4, grow=True)
            return build(tex, *args, **kw)
        monkeypatch.setattr(moderngl.Texture3D, "build_mipmaps", build_mipmaps)

    def _add(self, obj, nbytes: int, grow: bool = False):
        self.live[id(obj)] = self.live.get(id(obj), 0) + nbytes if grow else nbytes
        self.now += nbytes
        self.peak = max(self.peak, self.now)
        return obj


# Every registered method, at its defaults, in each variant its spec declares, and lit by an environment.
CASES = [(spec.name, dict(variant)) for spec in all_methods() for variant in ({}, *spec.variants.values())] + \
        [(spec.name, {"environment": True}) for spec in all_methods()]


def _sky(tmp_path):
    """An environment light: a uniform sky with a sun, from an HDR file."""
    import cv2
    import numpy as np

    from deltafield.scene.environment import load_environment

    image = np.full((32, 64, 3), 0.5, np.float32)
    image[4, 40] = (200.0, 180.0, 150.0)
    cv2.imwrite(str(tmp_path / "sky.hdr"), image[..., ::-1])
    return load_environment(str(tmp_path / "sky.hdr"))


@pytest.mark.parametrize("method, extra", CASES)
def test_the_estimate_is_the_bytes_a_renderer_allocates(ctx, monkeypatch, tmp_path, method, extra):
    extra = dict(extra)
    environment = _sky(tmp_path) if extra.pop("environment", False) else None
    scene = demo(64, 48, TINY | {"lpv_resolution": 12}, grey=0.5 if environment else None, method=method, **extra)
    scene.environment = environment
    with open_renderer(scene, ctx) as renderer:  # the context's shared objects made first, outside the count
        renderer.render_frame()
        renderer.images()
    counted = Allocations(monkeypatch)
    with open_renderer(scene, ctx) as renderer:
        renderer.render_frame()
        renderer.images()
        drawn = len(renderer.scene.lights)
    assert counted.now == 0  # everything released again
    # The estimate counts the kept shadow maps of as many lights as an environment
    # may give (Renderer.environment_light_count); the renderer keeps those it drew.
    kept = 2 * scene.settings.rsm_resolution ** 2 * 2 * limits.DEPTH if renderer.keeps_light_side else 0
    unused = kept * (limits.light_count(scene) - drawn)
    assert counted.peak == limits.estimate(scene).gpu_bytes - unused, limits.gpu_objects(scene)


def test_lights_share_one_pair_of_rsms_and_volumes_grow_with_the_cube():
    one = limits.estimate(tiny_demo(method="dlpv"))
    scene = tiny_demo(method="dlpv")
    scene.lights = scene.lights * 8
    # One RSM pair for all; each light keeps only its two depth maps and their exit depths.
    kept = 2 * scene.settings.rsm_resolution ** 2 * 2 * limits.DEPTH
    assert limits.estimate(scene).gpu_bytes == one.gpu_bytes + 7 * kept
    assert limits.estimate(scene).frame_s > 4 * one.frame_s
    big = limits.estimate(tiny_demo(method="dlpv", lpv_resolution=16))
    volumes = "volumes: delta, LPV of mu, O's opacity"
    assert big.gpu[volumes] == 8 * one.gpu[volumes]


def test_a_normal_scene_passes(ctx):
    result = limits.check_fits(demo(640, 480, {}), ctx)
    assert 0 < result.gpu_bytes < 2 ** 30 and 0 < result.host_bytes < 2 ** 30 and 0 < result.frame_s < 5
    assert limits.check_fits(tiny_demo(method="dvct")).gpu_bytes > 0  # limits from a throwaway context


def test_memory_refusal_gives_the_estimate_and_the_limit(ctx):
    scene = demo(640, 480, {})
    needed = limits.estimate(scene)
    with pytest.raises(InputError) as err:
        limits.check_fits(scene, ctx, available=needed.host_bytes)  # llvmpipe: the GPU's objects count too
    message = str(err.value)
    assert message.startswith("<demo>: camera 640x480, dvct, lpv_resolution 32, rsm_resolution 512, 1 light(s) "
                              "need about ")
    assert "more than the " in message and "this machine has available (MemAvailable)" in message
    assert "\n" not in message
    limits.check_fits(scene, ctx, available=needed.host_bytes + needed.gpu_bytes)  # exactly enough


def test_dvcts_unfilled_pixel_list_must_fit_a_storage_block(ctx, monkeypatch):
    small = limits.gl_limits(ctx) | {"GL_MAX_SHADER_STORAGE_BLOCK_SIZE": 2 ** 17}
    monkeypatch.setattr(limits, "gl_limits", lambda ctx=None: small)
    scene = demo(640, 480, TINY, method="dvct", lpv_resolution=8)
    with pytest.raises(InputError, match=r"^<demo>: camera 640x480: dvct's list of the pixels its upsampling leaves "
                                         r"to their own cones needs 1.2 MiB, more than .*GL_MAX_SHADER_STORAGE_BLOCK_"
                                         r"SIZE, 128.0 KiB: a smaller camera, or settings.dvct_gather_scale = 1$"):
        limits.check_fits(scene, ctx, available=2 ** 40)
    limits.check_fits(demo(640, 480, TINY, method="dvct", lpv_resolution=8, dvct_gather_scale=1), ctx,
                      available=2 ** 40)


def test_gl_size_limits_refuse_with_the_limit_named(ctx, monkeypatch):
    small = limits.gl_limits(ctx) | {"GL_MAX_TEXTURE_SIZE": 2048, "GL_MAX_3D_TEXTURE_SIZE": 64}
    monkeypatch.setattr(limits, "gl_limits", lambda ctx=None: small)
    with pytest.raises(InputError, match=r"^<demo>: camera 8000x6000: a side beyond this GL implementation's "
                                         r"largest 2D target, 2048 pixels \(GL_MAX_TEXTURE_SIZE\)$"):
        limits.check_fits(demo(8000, 6000), ctx)
    with pytest.raises(InputError, match=r"settings.rsm_resolution = 4096: .*largest 2D target"):
        limits.check_fits(demo(64, 48, TINY, rsm_resolution=4096, lpv_resolution=4), ctx, available=2 ** 40)
    with pytest.raises(InputError, match=r"settings.lpv_resolution = 80: beyond .* GL_MAX_3D_TEXTURE_SIZE, 64$"):
        limits.check_fits(demo(64, 48, TINY, lpv_resolution=80), ctx, available=2 ** 40)
    limits.check_fits(demo(64, 48, TINY, method="dr", lpv_resolution=80), ctx)  # dr has no volume


def _scene_file(tmp_path, width, height, settings, lights=None):
    doc = {
        "camera": {"width": width, "height": height,
                   "intrinsics": {"fx": 0.9 * width, "fy": 0.9 * width, "cx": (width - 1) / 2, "cy": (height - 1) / 2},
                   "world_to_camera": [[1.0, 0.0, 0.0, 0.0], [0.0, -0.8, 0.6, 0.0], [0.0, -0.6, -0.8, 1.0],
                                       [0.0, 0.0, 0.0, 1.0]]},
        "background": {"render_real_scene": True},
        "real": [{"shape": "quad", "size": [1.2, 1.2]}],
        "synthetic": [{"shape": "box", "size": [0.15, 0.15, 0.15]}],
        "lights": lights or [{"type": "directional", "direction": [-0.5, -0.7, -0.3], "irradiance": [3.0, 3.0, 3.0]}],
        "settings": settings,
    }
    return write_toml(tmp_path, doc)


@pytest.mark.parametrize("width, height, settings, expected", [
    # The issue's cases: a 16384x16384 camera needs more memory than any machine here has
    (16384, 16384, {"method": "dlpv", "lpv_resolution": 8, "rsm_resolution": 64, "propagation_steps": 4},
     r"camera 16384x16384, dlpv, .* need about \d+\.\d GiB \(arrays [^)]*\), more than the [\d.]+ GiB this machine "
     r"has available \(MemAvailable\); about \d+ s a frame$"),
    # a volume of 256^3 cells: 768 MiB storage buffers, beyond llvmpipe's 128 MiB shader storage block
    (64, 48, {"method": "dlpv", "lpv_resolution": 256, "rsm_resolution": 64, "propagation_steps": 4},
     r"settings.lpv_resolution = 256: the volume's SH storage buffers need 768.0 MiB each, more than this GL "
     r"implementation's GL_MAX_SHADER_STORAGE_BLOCK_SIZE, 128.0 MiB: at most lpv_resolution = 140 with dlpv here"),
])
def test_the_issues_cases_are_refused_in_one_line_and_nothing_is_written(tmp_path, cli, width, height, settings,
                                                                         expected):
    if limits.gl_limits().get("GL_MAX_SHADER_STORAGE_BLOCK_SIZE", 0) != 2 ** 27 and "storage" in expected:
        pytest.skip("the storage-block case is llvmpipe's limit")
    scene = _scene_file(tmp_path, width, height, settings)
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    run = cli("render", scene, "--out", out)
    assert run.rc == 2 and len(run.err_lines) == 1, run.err
    assert run.err_lines[0].startswith(f"deltafield: error: {scene}: ")
    assert re.search(expected, run.err_lines[0]), run.err_lines[0]
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]
