"""Differential Instant Radiosity (methods/dir.py): VPL sampling, the gather
against its NumPy oracle, determinism and the frame's delta, on a tiny demo;
VPL visibility against O (dir_visibility = "object") against its oracle, on
tiny hand-made cases and the tiny demo."""

from __future__ import annotations

import numpy as np
import pytest

from deltafield.errors import InputError
from deltafield.gpu.context import park
from deltafield.gpu.lpv import LPVGrid
from deltafield.gpu.occlusion import fill_enclosed, object_opacity
from deltafield.gpu.passes.base import colour_target
from deltafield.gpu.passes.dir_gather import DIRGatherPass
from deltafield.methods import open_renderer
from deltafield.methods.dir import DIRRenderer, ObjectOcclusion, TexelPool, VPLSet, sample_vpls, stratified_indices
from deltafield.oracle.cones import coverage
from deltafield.oracle.dir import gather_numpy, transmittance_numpy
from deltafield.scene.model import MeshInstance
from deltafield.scene.shapes import box_mesh
from helpers import to_toml, tiny_demo, write_toml


def _gbuffer(renderer):
    return tuple(renderer.read(f"gbuffer.{name}") for name in ("pos_id", "normal", "albedo"))


def test_vpl_count_is_checked(ctx):
    for bad in (0, 4097, 2.5):
        with pytest.raises(InputError, match="dir-vpls"):
            DIRRenderer(tiny_demo(method="dir", dir_vpls=bad), ctx)


def test_stratified_sampling_is_deterministic_and_stratified():
    rng = np.random.default_rng(3)
    weights = rng.random(500) * (rng.random(500) > 0.3)
    idx, p = stratified_indices(weights, 64)
    idx2, _ = stratified_indices(weights, 64)
    assert np.array_equal(idx, idx2)
    assert np.all(weights[idx] > 0)
    assert np.allclose(p, weights[idx] / weights.sum())
    # Stratification: how often a run of texels is chosen differs from its
    # expected count N * P(run) by less than 1.
    cdf = np.concatenate([[0.0], np.cumsum(weights) / weights.sum()])
    for lo, hi in ((0, 100), (100, 350), (0, 500), (250, 260)):
        expected = 64 * (cdf[hi] - cdf[lo])
        assert abs(np.sum((idx >= lo) & (idx < hi)) - expected) < 1.0 + 1e-9


def test_sampled_flux_sums_to_the_pool_when_every_texel_is_taken():
    # N a multiple of the pool, equal weights: every texel gets N / K samples,
    # whose fluxes add up to the texel's exactly.
    pool = TexelPool(np.zeros((4, 3)), np.tile([0.0, 1.0, 0.0], (4, 1)),
                     np.array([[1.0, 1.0, 1.0], [-1.0, -1.0, -1.0], [2.0, 0.0, 1.0], [-3.0, 0.0, 0.0]]),
                     np.full(4, 0.01))
    pool.flux /= np.abs(pool.flux).mean(axis=1, keepdims=True)  # equal weights
    vpls = sample_vpls(pool, 8)
    assert len(vpls) == 8
    assert np.allclose(vpls.flux.sum(axis=0), pool.flux.sum(axis=0))
    assert np.allclose(vpls.area, 0.01)  # never less than one texel's area


def test_gather_matches_the_numpy_oracle(ctx):
    renderer = DIRRenderer(tiny_demo(method="dir", dir_vpls=4), ctx)
    renderer.render_frame()
    assert len(renderer.delta_vpls) == 4 and len(renderer.object_vpls) == 4
    assert np.any(renderer.delta_vpls.flux < 0) and np.any(renderer.delta_vpls.flux > 0)
    gathered = renderer.read("gathered_irradiance")
    pos_id, normal, albedo = _gbuffer(renderer)
    geometry = pos_id[..., 3] > 0
    synthetic = geometry & (albedo[..., 3] > 0.5)
    real = geometry & ~synthetic
    expected = np.zeros_like(gathered, dtype=np.float64)
    expected[real] = gather_numpy(renderer.delta_vpls, pos_id[real, :3], normal[real, :3])
    expected[synthetic] = gather_numpy(renderer.object_vpls, pos_id[synthetic, :3], normal[synthetic, :3])
    assert real.sum() > 1000 and synthetic.sum() > 100
    scale = np.abs(expected).max()
    assert scale > 0
    assert np.max(np.abs(gathered - expected)) < 1e-4 * scale
    assert not np.any(gathered[~geometry])
    renderer.release()


def test_dir_is_deterministic(ctx):
    images = []
    for _ in range(2):
        with DIRRenderer(tiny_demo(method="dir", dir_vpls=16), ctx) as renderer:
            renderer.render_frame()
            renderer.render_frame()
            images.append(renderer.images().composite)
    assert np.array_equal(images[0], images[1])
    assert not np.array_equal(images[0], np.full_like(images[0], 0.5))


def test_dir_without_object_gives_exactly_zero_delta(ctx):
    scene = tiny_demo(method="dir")
    scene.synthetic = []
    with DIRRenderer(scene.with_settings(dir_vpls=64), ctx) as renderer:
        renderer.render_frame()
        assert len(renderer.delta_vpls) == 0 and len(renderer.object_vpls) == 0
        images = renderer.images()
    assert np.array_equal(images.composite, images.background)
    assert np.array_equal(images.delta_only, images.background)


def test_dir_darkens_the_shadow_and_lights_the_object(ctx):
    renderer = open_renderer(tiny_demo(method="dir", dir_vpls=64), ctx)
    renderer.render_frame()
    gathered = renderer.read("gathered_irradiance")
    _, _, albedo = _gbuffer(renderer)
    assert gathered[albedo[..., 3] > 0.5].mean() > 0  # O's indirect light
    images = renderer.images()
    delta = images.composite - images.background
    assert delta[~images.mask].mean() < 0
    renderer.release()


def test_vplset_packing():
    v = VPLSet(np.array([[1.0, 2.0, 3.0]]), np.array([[0.0, 1.0, 0.0]]), np.array([[-1.0, 0.5, 2.0]]), np.array([0.25]))
    assert np.array_equal(v.packed()[0], np.array([1, 2, 3, 0.25, 0, 1, 0, 0, -1, 0.5, 2, 0], np.float32))


# -- visibility against O (dir_visibility = "object") ----------------------------------------------

# A 16^3 grid of 6.25 cm cells over x, z in [-0.5, 0.5], y in [0, 1].
GRID = LPVGrid(np.array([-0.5, 0.0, -0.5]), 0.0625, 16)


def _slab_occlusion(lo, hi) -> ObjectOcclusion:
    """O an axis-aligned box from ``lo`` to ``hi`` (world), voxelized as dir does."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    vertices, faces = box_mesh(*(hi - lo))
    to_world = np.eye(4)
    to_world[:3, 3] = 0.5 * (lo + hi)
    box = MeshInstance("slab", vertices, faces, to_world, np.full(3, 0.5))
    return ObjectOcclusion.of(coverage(fill_enclosed(object_opacity(GRID, [box]))), GRID)


def _vpl_plane(count: int, flux: float) -> VPLSet:
    """count x count VPLs on the floor y = 0, x and z in (-0.4, 0.4), facing up."""
    u = (np.arange(count) + 0.5) / count * 0.8 - 0.4
    x, z = np.meshgrid(u, u, indexing="ij")
    k = count * count
    position = np.stack([x.ravel(), np.zeros(k), z.ravel()], axis=1)
    return VPLSet(position, np.tile([0.0, 1.0, 0.0], (k, 1)), np.full((k, 3), flux), np.full(k, 1e-4),
                  np.ones(k, bool))


class _Receivers:
    """A fake G-buffer of receivers, one per pixel of a (1, count) image."""

    def __init__(self, ctx, position, normal, on_object):
        count = len(position)
        self.size = (count, 1)
        rows = {"pos_id": np.c_[position, np.ones(count)], "normal": np.c_[normal, np.zeros(count)],
                "albedo": np.c_[np.full((count, 3), 0.5), np.asarray(on_object, float)]}
        for name, data in rows.items():
            setattr(self, name, ctx.texture(self.size, 4, np.ascontiguousarray(data, np.float32).tobytes(),
                                            dtype="f4"))

    def release(self):
        for tex in (self.pos_id, self.normal, self.albedo):
            tex.release()


def _gpu_gather(ctx, receivers, occlusion, delta, blocked, obj) -> np.ndarray:
    """The gather pass on hand-made VPL sets and receivers: (count, 3)."""
    gather_pass = DIRGatherPass.shared(ctx)
    buffer = gather_pass.make_buffer(64)
    data = np.concatenate([delta.packed(), blocked.packed(), obj.packed()])
    buffer.write(np.ascontiguousarray(data).tobytes())
    direct, direct_fbo = colour_target(ctx, receivers.size, "test.direct")
    gather_tex, into_direct, alone = gather_pass.make_targets(receivers.size, direct)
    occlusion.texture = gather_pass.make_volume(occlusion.coverage)
    try:
        gather_pass.run(gbuffer=receivers, vpl_buffer=buffer, irradiance=into_direct, gather=alone,
                        delta_count=len(delta), blocked_count=len(blocked), object_count=len(obj), grid=GRID,
                        occlusion=occlusion)
        return np.frombuffer(gather_tex.read(), np.float32).reshape(-1, 4)[:, :3].astype(np.float64)
    finally:
        park(ctx)  # before the framebuffers go (gpu/context.py)
        for obj_ in (into_direct, alone, direct_fbo, gather_tex, direct, buffer):
            obj_.release()
        occlusion.release()


def test_transmittance_of_the_oracle():
    occlusion = _slab_occlusion([-0.45, 0.35, -0.45], [0.45, 0.45, 0.45])  # across most of the grid
    # Through the slab: almost nothing; beside it or short of its box: exactly 1.
    assert transmittance_numpy(occlusion, [0.0, 0.05, 0.0], [0.1, 0.9, 0.0]) < 0.02
    assert transmittance_numpy(occlusion, [0.0, 0.05, 0.0], [0.1, 0.2, 0.0]) == 1.0
    assert transmittance_numpy(occlusion, [0.0, 0.6, 0.0], [0.3, 0.9, 0.1]) == 1.0
    # Left out within skip of each end: an end inside the slab sees through it.
    inside = [0.0, 0.4, 0.0]
    assert transmittance_numpy(occlusion, inside, [0.0, 0.9, 0.0]) < 0.2
    assert transmittance_numpy(occlusion, inside, [0.0, 0.9, 0.0], skip_a=0.2) == 1.0
    assert transmittance_numpy(occlusion, [0.0, 0.9, 0.0], inside, skip_b=0.2) == 1.0
    empty = ObjectOcclusion.of(np.zeros((16, 16, 16), np.float32), GRID)
    assert transmittance_numpy(empty, [0.0, 0.05, 0.0], [0.1, 0.9, 0.0]) == 1.0


def test_visibility_gather_matches_the_numpy_oracle(ctx):
    # A partly covering O: a slab over half the floor plus a random cloud, so that
    # the march weighs fractional coverage along varied lengths.
    occlusion = _slab_occlusion([-0.5, 0.3, -0.3], [0.05, 0.42, 0.35])
    rng = np.random.default_rng(7)
    cloud = occlusion.coverage.copy()
    cloud[7:11, 8:12, 6:10] = np.maximum(cloud[7:11, 8:12, 6:10], 0.6 * rng.random((4, 4, 4)))
    occlusion = ObjectOcclusion.of(cloud, GRID)

    def vpls(count, tested, sign=1.0):
        position = np.c_[rng.uniform(-0.4, 0.4, count), rng.uniform(0.0, 0.2, count), rng.uniform(-0.4, 0.4, count)]
        normal = rng.normal(size=(count, 3)) + [0.0, 2.0, 0.0]
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        return VPLSet(position, normal, sign * rng.uniform(0.1, 1.0, (count, 3)), rng.uniform(1e-4, 1e-2, count),
                      np.full(count, tested))

    def joined(*sets):
        return VPLSet(*(np.concatenate(parts) for parts in zip(*(dataclass_fields(v) for v in sets))))

    # Each set with tested and untested VPLs, of both signs.
    delta = joined(vpls(3, False), vpls(3, False, -1.0), vpls(3, True), vpls(2, True, -1.0))
    blocked = vpls(5, True)
    obj = joined(vpls(3, True), vpls(3, False))
    count = 24
    position = np.c_[rng.uniform(-0.4, 0.4, count), rng.uniform(0.5, 0.9, count), rng.uniform(-0.4, 0.4, count)]
    normal = rng.normal(size=(count, 3)) - [0.0, 2.0, 0.0]
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    on_object = np.arange(count) % 3 == 0
    receivers = _Receivers(ctx, position, normal, on_object)
    try:
        gathered = _gpu_gather(ctx, receivers, occlusion, delta, blocked, obj)
    finally:
        receivers.release()
    expected = np.zeros((count, 3))
    real = ~on_object
    expected[real] = (gather_numpy(delta, position[real], normal[real], occlusion)
                      + gather_numpy(blocked, position[real], normal[real], occlusion, blocked=True))
    expected[on_object] = gather_numpy(obj, position[on_object], normal[on_object], occlusion,
                                       receiver_on_object=True)
    free = np.zeros((count, 3))
    free[real] = gather_numpy(delta, position[real], normal[real])
    free[on_object] = gather_numpy(obj, position[on_object], normal[on_object])
    scale = np.abs(expected).max()
    assert scale > 0
    assert np.abs(expected - free).max() > 0.1 * scale  # O's visibility matters in this case
    assert np.max(np.abs(gathered - expected)) < 1e-4 * scale


def dataclass_fields(v: VPLSet) -> tuple:
    return v.position, v.normal, v.flux, v.area, v.tested


def test_an_opaque_slab_blocks_the_bounce_between_real_surfaces(ctx):
    # A floor of real VPLs below receivers 0.8 m up looking down; O a slab
    # at mid-height (y 0.35..0.45) over x < FACE: it blocks the VPLs whose
    # segment crosses y = 0.4 at x < FACE. The face is at a cell's centre.
    face = -0.03125
    occlusion = _slab_occlusion([-0.45, 0.35, -0.45], [face, 0.45, 0.45])
    floor = _vpl_plane(12, 0.05)
    position = np.array([[0.0, 0.8, -0.05], [0.1, 0.8, 0.05], [0.0, 0.2, 0.0]])  # the last below O's box
    normal = np.tile([0.0, -1.0, 0.0], (3, 1))
    receivers = _Receivers(ctx, position, normal, [False] * 3)
    try:
        gathered = _gpu_gather(ctx, receivers, occlusion, VPLSet.empty(), floor, VPLSet.empty())
    finally:
        receivers.release()
    unoccluded = gather_numpy(floor, position[:2], normal[:2])
    share = np.zeros(2)
    for i, receiver in enumerate(position[:2]):
        crossing_x = 0.5 * (floor.position[:, 0] + receiver[0])
        hidden = VPLSet(*(f[crossing_x < face] for f in dataclass_fields(floor)))
        share[i] = gather_numpy(hidden, receiver[None], normal[:1])[0, 0] / unoccluded[i, 0]
    assert 0.25 < share.min() and share.max() < 0.45
    ratio = gathered[:2, 0] / unoccluded[:, 0]  # the blocked set's delta over the unoccluded irradiance
    assert np.all(gathered[:2] < 0)
    # Measured -1.21 and -1.13 times the share: the voxelized O is about half a cell
    # wider than the slab (its face's cell is half covered, trilinear reads half a cell further).
    assert np.all(ratio < -1.0 * share) and np.all(ratio > -1.35 * share), (ratio, share)
    assert np.array_equal(gathered[2], np.zeros(3))  # segments short of O's box: exactly no delta


def test_without_object_visibility_changes_nothing(ctx):
    scene = tiny_demo(method="dir", dir_vpls=32)
    scene.synthetic = []
    images = {}
    for mode in ("none", "object"):
        with DIRRenderer(scene.with_settings(dir_visibility=mode), ctx) as renderer:
            renderer.render_frame()
            assert len(renderer.blocked_vpls) == 0
            images[mode] = renderer.images()
    for name in ("composite", "delta_only"):
        assert np.array_equal(getattr(images["none"], name), getattr(images["object"], name))
    assert np.array_equal(images["object"].composite, images["object"].background)


def test_visibility_in_the_frame_matches_the_oracle(ctx):
    renderer = DIRRenderer(tiny_demo(method="dir", dir_vpls=4, dir_visibility="object"), ctx)
    renderer.render_frame()
    assert len(renderer.delta_vpls) == len(renderer.blocked_vpls) == len(renderer.object_vpls) == 4
    # Tested against O: the real surfaces' VPLs of rho, not O's own nor mu's (mu has no O).
    assert not np.any(renderer.delta_vpls.tested)
    assert np.all(renderer.blocked_vpls.tested)
    # O is the demo's sphere of radius 0.1 m at (-0.07, 0.1, 0.02).
    object_vpls_on_o = np.linalg.norm(renderer.object_vpls.position - [-0.07, 0.1, 0.02], axis=1) < 0.105
    assert np.array_equal(renderer.object_vpls.tested, ~object_vpls_on_o)
    gathered = renderer.read("gathered_irradiance")
    pos_id, normal, albedo = _gbuffer(renderer)
    geometry = pos_id[..., 3] > 0
    synthetic = geometry & (albedo[..., 3] > 0.5)
    real = geometry & ~synthetic
    rng = np.random.default_rng(1)
    occlusion = renderer.occlusion
    errors, changes, scale = [], [], 0.0
    for mask, on_object in ((real, False), (synthetic, True)):
        pick = rng.choice(np.flatnonzero(mask), 60, replace=False)
        p, n = pos_id.reshape(-1, 4)[pick, :3], normal.reshape(-1, 4)[pick, :3]
        if on_object:
            expected = gather_numpy(renderer.object_vpls, p, n, occlusion, receiver_on_object=True)
            free = gather_numpy(renderer.object_vpls, p, n)
        else:
            expected = (gather_numpy(renderer.delta_vpls, p, n, occlusion)
                        + gather_numpy(renderer.blocked_vpls, p, n, occlusion, blocked=True))
            free = gather_numpy(renderer.delta_vpls, p, n)
        errors.append(np.abs(gathered.reshape(-1, 3)[pick] - expected).max())
        changes.append(np.abs(expected - free).max())
        scale = max(scale, np.abs(expected).max())
    assert scale > 0 and max(errors) < 1e-4 * scale
    # Visibility matters on the real receivers (O spans two of the 8^3 cells here: on its
    # own receivers the two cells left out next to them are nearly all of it).
    assert changes[0] > 0.1 * scale, changes
    renderer.release()


def test_visibility_holds_the_blocked_bounce(ctx):
    # With O's visibility the real surfaces lose the bounce O blocks: their delta is lower.
    deltas = {}
    for mode in ("none", "object"):
        with DIRRenderer(tiny_demo(method="dir", dir_vpls=64, dir_visibility=mode), ctx) as renderer:
            renderer.render_frame()
            images = renderer.images()
            deltas[mode] = (images.delta_only - images.background)[~images.mask].sum()
    assert deltas["object"] < deltas["none"]


def test_bad_visibility_is_one_line_error(ctx, cli, tmp_path):
    with pytest.raises(InputError, match="dir-visibility"):
        DIRRenderer(tiny_demo(method="dir", dir_visibility="sometimes"), ctx)
    doc = {"camera": {"width": 32, "height": 24, "intrinsics": {"fx": 28.0, "fy": 28.0, "cx": 15.5, "cy": 11.5},
                      "world_to_camera": [[1.0, 0.0, 0.0, 0.0], [0.0, -0.6, -0.8, 0.0], [0.0, 0.8, -0.6, 1.5],
                                          [0.0, 0.0, 0.0, 1.0]]},
           "background": {"render_real_scene": True},
           "real": [{"name": "table", "shape": "quad", "size": [1.6, 1.2], "albedo": [0.7, 0.7, 0.7]}],
           "synthetic": [{"name": "box", "shape": "box", "size": [0.2, 0.2, 0.2], "albedo": [0.9, 0.4, 0.05]}],
           "lights": [{"type": "directional", "direction": [0.3, -1.0, -0.2], "irradiance": [3.0, 3.0, 3.0]}],
           "settings": {"method": "dir", "lpv_resolution": 8, "rsm_resolution": 64, "dir_visibility": "sometimes"}}
    path = write_toml(tmp_path, doc)
    out = tmp_path / "out"
    cases = [(path, ()), (write_toml(tmp_path, to_toml(doc).replace('"sometimes"', '"object"'), "good.toml"),
                          ("--dir-visibility", "always")),
             (write_toml(tmp_path, to_toml(doc).replace('"dir"', '"dlpv"').replace('"sometimes"', '"object"'),
                         "other_method.toml"), ())]
    for scene, extra in cases:
        result = cli("render", scene, "--out", out, *extra)
        lines = result.err.splitlines()
        assert result.rc == 2 and len(lines) == 1 and "Traceback" not in result.err, result.err
        assert lines[0].startswith("deltafield: error: ") and "dir_visibility" in lines[0].replace("-", "_")
        assert not out.exists()
