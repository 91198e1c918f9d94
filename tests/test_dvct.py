"""Delta cone tracing: the GPU passes against the NumPy oracle (oracle/cones.py),
the cones' radiometry against analytic answers, and the method's physics."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from deltafield.cli import main
from deltafield.errors import InputError
from deltafield.gpu.lpv import LPVGrid, SHVolumes
from deltafield.gpu.passes.cone_gather import ConeGatherPass
from deltafield.gpu.passes.cone_pack import DELTA_PACKS, REAL_PACKS, ConePackPass, make_packs
from deltafield.gpu.passes.downsample import DownsamplePass, mip_texture
from deltafield.gpu.passes.gbuffer import GBufferPass
from deltafield.gpu.passes.publish import PublishPass
from deltafield.methods import open_renderer
from deltafield.methods.dvct import ConeVolumes
from deltafield.oracle import cones, sh
from deltafield.scene.demo import demo_scene
from deltafield.scene.settings import Settings

RES = 8
CELL = 0.1
ORIGIN = np.array([-0.4, 0.0, -0.4])


def _empty_volumes(n, emission_delta=None, emission_real=None, sigma_real=None, sigma_object=None,
                   emission_object=None):
    zero = np.zeros((n, n, n))
    zero_sh = np.zeros((n, n, n, 3, 4))
    return {"sigma_real": cones.mip_chain(zero if sigma_real is None else sigma_real),
            "sigma_object": cones.mip_chain(zero if sigma_object is None else sigma_object),
            "emission_real": cones.mip_chain(zero_sh if emission_real is None else emission_real),
            "emission_delta": cones.mip_chain(zero_sh if emission_delta is None else emission_delta),
            "emission_object": cones.mip_chain(zero_sh if emission_object is None else emission_object)}


def test_cone_sets_tile_the_hemisphere_and_a_uniform_sky_gives_pi_l():
    for count in cones.CONE_COUNTS:
        dirs, weights, omega = cones.cone_set(count)
        assert np.allclose(np.linalg.norm(dirs, axis=1), 1.0) and np.all(dirs[:, 2] > 0)
        assert weights.sum() == pytest.approx(np.pi, rel=1e-12)
        assert omega * count == pytest.approx(2 * np.pi)
    with pytest.raises(ValueError, match="one of"):
        cones.cone_set(7)


def test_mip_chain_keeps_the_mean_and_a_planes_optical_depth():
    rng = np.random.default_rng(1)
    v = rng.uniform(size=(8, 8, 8))
    levels = cones.mip_chain(v)
    assert [lv.shape[0] for lv in levels] == [8, 4, 2, 1]
    assert all(lv.mean() == pytest.approx(v.mean()) for lv in levels)
    # A wall one cell thick (coverage 1/2: isotropic) blocks half the light at every level.
    wall = np.zeros((8, 8, 8))
    wall[:, :, 3] = cones.extinction(0.5, CELL)
    for lv, size in zip(cones.mip_chain(wall), (1, 2, 4, 8)):
        depth = lv[0, 0, :].sum() * CELL * size
        assert np.exp(-depth) == pytest.approx(0.5, rel=1e-9)


@pytest.mark.parametrize("distance_cells", [4, 8])
def test_an_emitting_plane_gives_its_form_factors_irradiance(distance_cells):
    """A plane of VPLs facing the receiver (exitance phi / s^2): the cones' irradiance
    against the sum of phi/pi cos cos / r^2 over its cells. Measured for 16 cones:
    1.02 at 4 cells, 1.44 at 8 (9 cones: 1.46, 1.12): the march over-counts where
    it moves to a coarser level while crossing the plane (docs/radiometry.md)."""
    n = 32
    em = np.zeros((n, n, n, 3, 4))
    z = 2 + distance_cells
    em[z] = sh.vpl_coeffs(np.ones(3), np.array([0.0, 0.0, -1.0]))
    x = (np.array([16, 16, 2]) + 0.5) * CELL
    cy, cx = np.meshgrid(np.arange(n) + 0.5, np.arange(n) + 0.5, indexing="ij")
    d = np.stack([cx * CELL - x[0], cy * CELL - x[1], np.full_like(cx, (z + 0.5) * CELL - x[2])], -1)
    r2 = (d ** 2).sum(-1)
    cos = d[..., 2] / np.sqrt(r2)
    want = (cos * cos / (np.pi * r2)).sum()
    e_rho, e_mu = cones.gather(x, np.array([0.0, 0.0, 1.0]), 16, _empty_volumes(n, emission_delta=em),
                               np.zeros(3), CELL, 1.0)
    assert not e_mu.any()
    assert e_rho[0] == pytest.approx(want, rel=0.45)


@pytest.mark.parametrize("distance_cells", [10, 12, 16, 24])
def test_a_receiver_outside_the_volume_gets_an_emitters_light(distance_cells):
    """A receiver outside the volume (2 to 16 cells beyond its face), facing one
    VPL at its centre: its cones start where they enter the volume, and the
    irradiance is the point's Phi / (pi r^2) within what the cones give inside
    (measured, 32 cones: 1.45 / 1.25 / 0.91 / 1.05 of it at 10 / 12 / 16 / 24
    cells; 1.36 and 1.48 at 3 and 6 cells inside). Turned away, exactly none."""
    n = 16
    own = np.zeros((n, n, n, 3, 4))
    own[8, 8, 8] = sh.vpl_coeffs(np.ones(3), np.array([0.0, 0.0, -1.0]))
    vol = _empty_volumes(n, emission_object=own)
    x = (np.array([8, 8, 8]) + 0.5) * CELL - np.array([0.0, 0.0, distance_cells * CELL])
    e_rho, e_mu = cones.gather(x, np.array([0.0, 0.0, 1.0]), 32, vol, np.zeros(3), CELL, 2.0)
    assert not e_mu.any()
    assert 0.85 < e_rho[0] * np.pi * (distance_cells * CELL) ** 2 < 1.5
    e_rho, e_mu = cones.gather(x, np.array([0.0, 0.0, -1.0]), 32, vol, np.zeros(3), CELL, 2.0)
    assert not e_rho.any() and not e_mu.any()


def test_os_own_light_is_read_from_nearer_than_the_cones_start():
    """A real receiver one cell from O's lit surface: with the cones starting 2
    cells out, O's own light is still read from 1 cell (its foot, where O's
    bounce is strongest); the delta's and the real emission there are not (the
    start keeps a receiver from reading its own surface). O's receivers do not
    read O's own light so near (it would light O by itself)."""
    n = 16
    sheet = np.zeros((n, n, n, 3, 4))
    sheet[2] = sh.vpl_coeffs(np.ones(3), np.array([0.0, 0.0, -1.0]))  # z = 2: 1 cell above the receiver
    x = (np.array([8, 8, 1]) + 0.5) * CELL
    up = np.array([0.0, 0.0, 1.0])
    near, _ = cones.gather(x, up, 16, _empty_volumes(n, emission_object=sheet), np.zeros(3), CELL, 2.0)
    far, _ = cones.gather(x, up, 16, _empty_volumes(n, emission_object=sheet), np.zeros(3), CELL, 1.5)
    as_delta, _ = cones.gather(x, up, 16, _empty_volumes(n, emission_delta=sheet), np.zeros(3), CELL, 2.0)
    on_o, _ = cones.gather(x, up, 16, _empty_volumes(n, emission_object=sheet), np.zeros(3), CELL, 2.0,
                           receiver_is_object=True)
    # A start of 1.5 reads the sheet's cell in the march, a start of 2 in the near
    # step: the same (measured 134.4 and 133.9; the plane's exact irradiance is 100).
    assert near[0] > 0 and near[0] == pytest.approx(far[0], rel=0.02)
    # From 2 cells the march reads only the sheet's far tent (measured 0.63 of it).
    assert as_delta[0] < 0.7 * near[0] and on_o[0] == pytest.approx(as_delta[0], rel=1e-12)


def test_an_occluder_in_rho_blocks_the_real_light_behind_it():
    """A real emitting plane, and O's wall (coverage 1/2) between it and the
    receiver: rho gets what the wall lets through. A slab lets exp(-ln 2 / cos)
    through at each angle: 0.445 of this plane's light; the cones let 0.344
    through (measured: sampling the wall's coarser levels a footprint apart
    over-counts its optical depth by about a third on oblique cones)."""
    n = 16
    real = np.zeros((n, n, n, 3, 4))
    real[10] = sh.vpl_coeffs(np.ones(3), np.array([0.0, 0.0, -1.0]))
    wall = np.zeros((n, n, n))
    wall[5] = cones.extinction(0.5, CELL)
    x = (np.array([8, 8, 1]) + 0.5) * CELL
    e_rho, e_mu = cones.gather(x, np.array([0.0, 0.0, 1.0]), 16,
                               _empty_volumes(n, emission_real=real, sigma_object=wall), np.zeros(3), CELL, 1.0)
    assert e_mu[0] > 0
    assert e_rho[0] / e_mu[0] == pytest.approx(0.445, abs=0.12)
    # Without O's wall the two traces are the same: exactly no delta.
    e_rho, e_mu = cones.gather(x, np.array([0.0, 0.0, 1.0]), 16, _empty_volumes(n, emission_real=real),
                               np.zeros(3), CELL, 1.0)
    assert np.array_equal(e_rho, e_mu)


def test_o_does_not_block_its_own_light():
    """O's own emission sits in O's cells; its light leaves O outwards, so O's
    extinction does not dim it, while it does dim the real light behind O."""
    n = 16
    own = np.zeros((n, n, n, 3, 4))
    own[6] = sh.vpl_coeffs(np.ones(3), np.array([0.0, 0.0, -1.0]))
    wall = np.zeros((n, n, n))
    wall[6] = cones.extinction(0.9, CELL)
    x = (np.array([8, 8, 1]) + 0.5) * CELL
    normal = np.array([0.0, 0.0, 1.0])
    free, _ = cones.gather(x, normal, 16, _empty_volumes(n, emission_object=own), np.zeros(3), CELL, 1.0)
    walled, _ = cones.gather(x, normal, 16, _empty_volumes(n, emission_object=own, sigma_object=wall),
                             np.zeros(3), CELL, 1.0)
    assert free[0] > 0 and np.array_equal(free, walled)
    as_delta, _ = cones.gather(x, normal, 16, _empty_volumes(n, emission_delta=own, sigma_object=wall),
                               np.zeros(3), CELL, 1.0)
    assert as_delta[0] < 0.8 * free[0]  # measured 0.69: the wall dims the light emitted in its cells


def _environment_texture(ctx, image):
    import moderngl

    tex = ctx.texture((image.shape[1], image.shape[0]), 3, image.astype("f4").tobytes(), dtype="f4")
    tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
    tex.repeat_x, tex.repeat_y = True, False
    return tex


def _gpu_volumes(ctx, vol, environment=None):
    n = vol["sigma_real"][0].shape[0]
    down = DownsamplePass(ctx)
    sigma = {}
    for name in ("sigma_real", "sigma_object"):
        sigma[name] = mip_texture(ctx, n, 1, name, vol[name][0].astype("f4").tobytes())
        down.run(texture=sigma[name])
    emission = {}
    for name in ("emission_real", "emission_delta", "emission_object"):
        emission[name] = SHVolumes(ctx, n, 1, name, mipmapped=True)
        emission[name].upload([vol[name][0]])
        PublishPass(ctx).run(unpropagated=None, volumes=emission[name])
        for tex in emission[name].textures[0]:
            down.run(texture=tex)
    sky = np.zeros((1, 1, 3)) if environment is None else environment
    volumes = ConeVolumes(sigma["sigma_real"], sigma["sigma_object"], emission["emission_real"],
                          emission["emission_delta"], emission["emission_object"], _environment_texture(ctx, sky))
    volumes.real_pack = make_packs(ctx, n, REAL_PACKS, "real_pack")
    volumes.delta_pack = make_packs(ctx, n, DELTA_PACKS, "delta_pack")
    atlas = _atlas(ctx, vol["emission_object"][0], vol["emission_delta"][0])
    for part, packs in (("real", volumes.real_pack), ("delta", volumes.delta_pack)):
        ConePackPass(ctx).run(volumes=volumes, packs=packs, part=part, atlas=atlas)
    atlas.release()
    return volumes


def _atlas(ctx, everything, indirect):
    """An injection atlas holding two SH fields ((z, y, x, rgb, 4) each) in its two triples."""
    from deltafield.gpu.lpv import Atlas

    n = everything.shape[0]
    atlas = Atlas.make(ctx, n, "test.atlas")
    (tiles_x, _), (w, h) = atlas.tiles, atlas.size
    for field, textures in ((everything, atlas.everything), (indirect, atlas.indirect)):
        for ch, tex in enumerate(textures):
            image = np.zeros((h, w, 4), np.float32)
            for z in range(n):
                x0, y0 = (z % tiles_x) * n, (z // tiles_x) * n
                image[y0:y0 + n, x0:x0 + n] = field[z, :, :, ch]
            tex.write(image.tobytes())
    return atlas


@pytest.mark.parametrize("object_opacity", ["extinction", "coverage"])
def test_cone_gather_matches_the_oracle(ctx, object_opacity):
    rng = np.random.default_rng(5)
    n = RES
    sparse = rng.uniform(size=(n, n, n)) < 0.3
    vol = _empty_volumes(n, emission_real=rng.uniform(0, 1, (n, n, n, 3, 4)) * sparse[..., None, None],
                         emission_delta=rng.normal(0, 0.3, (n, n, n, 3, 4)) * sparse[..., None, None],
                         emission_object=rng.uniform(0, 1, (n, n, n, 3, 4)) * ~sparse[..., None, None],
                         sigma_real=rng.uniform(0, 6, (n, n, n)) * (rng.uniform(size=(n, n, n)) < 0.2),
                         sigma_object=rng.uniform(0, 6 if object_opacity == "extinction" else 0.99, (n, n, n))
                         * (rng.uniform(size=(n, n, n)) < 0.2))
    # A small sky with a bright patch: the cones end on it.
    sky = rng.uniform(0.0, 0.3, (4, 8, 3))
    sky[1, 2] = (4.0, 3.0, 2.0)
    volumes = _gpu_volumes(ctx, vol, sky)
    # A 4 x 3 G-buffer of receivers: random points and normals, the middle row on
    # O; the last row real receivers outside the volume (2 to 6 cells out on x),
    # turned towards it, whose cones start where they enter it.
    size = (4, 3)
    points = ORIGIN + rng.uniform(1.5, n - 1.5, (3, 4, 3)) * CELL
    points[2, :, 0] = ORIGIN[0] + np.array([-2.0, -6.0, n + 2.0, n + 6.0]) * CELL
    normals = rng.normal(size=(3, 4, 3))
    normals[2, :, 0] = 2.0 * np.sign(ORIGIN[0] + 0.5 * n * CELL - points[2, :, 0])
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    gpass = GBufferPass(ctx)
    gbuffer = gpass.make_targets(size, "test")
    is_object = np.zeros((3, 4, 1))
    is_object[1] = 1.0
    # ids: 1 on the real receivers, 2 (the first of O's) on O's
    gbuffer.pos_id.write(np.concatenate([points, 1.0 + is_object], -1).astype("f4").tobytes())
    gbuffer.normal.write(np.concatenate([normals, np.zeros((3, 4, 1))], -1).astype("f4").tobytes())
    gbuffer.albedo.write(np.concatenate([np.ones((3, 4, 3)), is_object], -1).astype("f4").tobytes())
    direct = ctx.texture(size, 4, dtype="f4")
    gather = ConeGatherPass(ctx)
    targets = gather.make_targets(size, direct, 1)
    targets.into_direct.clear(0.0, 0.0, 0.0, 0.0)
    grid = LPVGrid(ORIGIN, CELL, n)
    # 6 cones reach footprints wider than the coarsest level's cell; a start of 2
    # cells reads O's own light one cell out first.
    for count, start in ((6, 1.0), (9, 2.0), (64, 1.0)):
        targets.into_direct.clear(0.0, 0.0, 0.0, 0.0)
        gather.run(gbuffer=gbuffer, grid=grid, volumes=volumes, targets=targets, cone_count=count,
                   start_cells=start, object_opacity=object_opacity, first_object_id=2)
        got = np.frombuffer(targets.gather.read(), np.float32).reshape(3, 4, 4)[..., :3]
        want = np.zeros((3, 4, 3))
        for j in range(3):
            for i in range(4):
                e_rho, e_mu = cones.gather(points[j, i], normals[j, i], count, vol, ORIGIN, CELL, start,
                                           receiver_is_object=bool(is_object[j, i, 0]),
                                           object_opacity=object_opacity, environment=sky)
                want[j, i] = e_rho if is_object[j, i, 0] else e_rho - e_mu
        assert np.abs(want).max() > 0 and np.abs(want[2]).min() > 0  # the outside receivers see the volume
        assert np.abs(got - want).max() < 1e-4 * np.abs(want).max()
        # The direct-irradiance target got the same, added.
        assert np.allclose(np.frombuffer(direct.read(), np.float32).reshape(3, 4, 4)[..., :3], got)


TINY = Settings.of(method="dvct", lpv_resolution=16, rsm_resolution=128, dvct_gather_scale=1)


def _tiny(**settings):
    scene = demo_scene(96, 72, TINY.replace(**settings))
    return scene


def test_without_object_the_delta_is_exactly_zero(ctx):
    scene = _tiny()
    scene.synthetic = []
    with open_renderer(scene, ctx) as renderer:
        renderer.render_frame()
        images = renderer.images()
        assert not renderer.read("cone_gather").any()
    assert np.array_equal(images.composite, images.background)
    assert np.array_equal(images.delta_only, images.background)


def test_real_surfaces_outside_the_volume_get_the_delta_it_holds(ctx):
    """The table beyond the volume's box takes the sphere's delta through the cones
    that enter the box (before, their march ended at once: no delta there)."""
    with open_renderer(_tiny(dvct_gather_scale=4), ctx) as renderer:
        renderer.render_frame()
        gather = renderer.read("cone_gather")
        pos_id = renderer.read("gbuffer.pos_id")
        grid = renderer.grid
    cell = (pos_id[..., :3] - grid.origin_world) / grid.cell_size_m
    outside = (pos_id[..., 3] == 1) & np.any((cell < 0) | (cell >= grid.resolution), axis=-1)
    assert outside.sum() > 100
    assert np.count_nonzero(np.abs(gather[outside]).max(axis=-1) > 0) > 0.5 * outside.sum()


def test_the_sphere_tints_the_table_and_its_shadow_removes_bounce(ctx):
    """Beside the sphere's lit side the table gains the yellow sphere's bounce and
    loses some of the red card's, which the sphere now blocks: green up, blue
    about nothing, red below green (the path tracer: +0.002, +0.032, -0.000 there
    on the 320x240 demo; dvct (32 cones) measured -0.072, +0.049, -0.004 here: the card's
    light over-blocked, the sphere's bounce too weak); on its shadow side, where
    the sphere blocks the card's bounce and the table no longer reflects, red
    goes down (path tracer -0.091, dvct -0.018)."""
    with open_renderer(_tiny(), ctx) as renderer:
        renderer.render_frame()
        gather = renderer.read("cone_gather")
        pos_id = renderer.read("gbuffer.pos_id")
        albedo = renderer.read("gbuffer.albedo")
    table = (pos_id[..., 3] == 1) & (albedo[..., 3] < 0.5)
    sphere = [m for m in renderer.scene.synthetic][0]
    lo, hi = sphere.bounds_world()
    centre = 0.5 * (lo + hi)
    radius = 0.5 * (hi - lo)[0]
    d = pos_id[..., :3] - centre
    near = table & (np.hypot(d[..., 0], d[..., 2]) < 2.0 * radius)
    light = -np.asarray(renderer.scene.lights[0].direction_world)
    lit_side = near & ((d[..., 0] * light[0] + d[..., 2] * light[2]) > 0.5 * radius)
    shadow_side = near & ((d[..., 0] * light[0] + d[..., 2] * light[2]) < -0.5 * radius)
    assert lit_side.sum() > 20 and shadow_side.sum() > 20
    bounce = gather[lit_side].mean(axis=0)
    assert bounce[1] > 0 and abs(bounce[2]) < 0.5 * bounce[1] and bounce[0] < bounce[1]
    shadow = gather[shadow_side].mean(axis=0)
    assert shadow[0] < 0 and shadow[0] < shadow[1]


def test_reduced_resolution_gather_stays_close(ctx):
    images = {}
    for scale in (1, 4):
        with open_renderer(_tiny(dvct_gather_scale=scale), ctx) as renderer:
            renderer.render_frame()
            images[scale] = renderer.images()
    real = ~images[1].mask
    delta1 = images[1].composite - images[1].background
    delta4 = images[4].composite - images[4].background
    err = np.abs(delta4 - delta1)[real].sum() / np.abs(delta1)[real].sum()
    assert err < 0.15, f"upsampled delta off by {err:.3f} of the full-resolution one"


def test_a_second_bounce_sends_on_what_the_real_surfaces_gather(ctx):
    """dvct_real_bounces 2 adds the first bounce gathered again at the real
    surfaces: more light on every channel, less than the largest albedo times
    the first (measured 0.18 red, 0.06 green and blue), and most in red, which
    the red card sends back to the floor and the floor to it."""
    emitted = {}
    for bounces in (1, 2):
        with open_renderer(_tiny(dvct_real_bounces=bounces), ctx) as renderer:
            renderer.render_frame()
            emitted[bounces] = renderer.read("real_emission_volume")[..., 0].sum(axis=(0, 1, 2))
    albedo_max = max(float(np.max(m.albedo_rgb)) for m in renderer.scene.real)
    added = (emitted[2] - emitted[1]) / emitted[1]
    assert np.all(added > 0.01) and np.all(added < albedo_max)
    assert added[0] > 2 * added[1] and added[0] > 2 * added[2]


def test_the_delta_volume_read_after_new_lights_is_the_last_frames(ctx):
    """The delta's emission volumes are published from the injection atlas when read;
    new lights rebuild the real scene's emission in that atlas, and the volume read
    after them is still the last frame's, not the real scene's."""
    with open_renderer(_tiny(), ctx) as renderer:
        renderer.render_frame()
        before = renderer.images().volume_dc
        renderer.render_frame()
        renderer.set_lights(renderer.scene.lights)
        after = renderer.images().volume_dc
    assert before.any() and np.array_equal(before, after)


def test_pixels_the_upsampling_cannot_fill_get_their_own_cones(ctx):
    """The listed pixels (an edge, a thin part of O) get what the full-resolution
    gather gives them, in the gather and in the direct irradiance it is added to."""
    reads = {}
    for scale in (1, 4):
        with open_renderer(_tiny(dvct_gather_scale=scale), ctx) as renderer:
            renderer.render_frame()
            reads[scale] = {name: renderer.read(name) for name in ("cone_gather", "direct_irradiance")}
            if scale == 4:
                unfilled = renderer.gather_targets.unfilled_pixels()
    assert len(unfilled) > 0
    assert len(np.unique(unfilled, axis=0)) == len(unfilled)  # each once
    x, y = unfilled.T
    full, low = reads[1]["cone_gather"][y, x], reads[4]["cone_gather"][y, x]
    assert np.abs(full).max() > 0
    np.testing.assert_allclose(low, full, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(reads[4]["direct_irradiance"][y, x], reads[1]["direct_irradiance"][y, x],
                               rtol=1e-4, atol=1e-6)


def test_more_unfilled_pixels_than_work_groups_are_all_traced(ctx):
    """A dispatch may ask for at most MAX_UNFILLED_GROUPS groups; past it each group
    traces several listed pixels. With one group of 8 allowed, the same gather."""
    reads = {}
    for cap in (None, 1):
        with open_renderer(_tiny(dvct_gather_scale=16), ctx) as renderer:
            if cap is not None:
                renderer.gather_pass = ConeGatherPass(ctx, max_unfilled_groups=cap, unfilled_group_size=8)
            renderer.render_frame()
            reads[cap] = renderer.read("cone_gather"), len(renderer.gather_targets.unfilled_pixels())
    assert reads[1][1] > 3 * 8  # each invocation of the one group traces several pixels
    assert reads[1][1] == reads[None][1] and np.array_equal(reads[None][0], reads[1][0])


@pytest.mark.parametrize("option,value", [("--dvct-cones", "7"), ("--dvct-start-cells", "0.1"),
                                          ("--dvct-gather-scale", "3")])
def test_bad_dvct_settings_are_one_line_errors(tmp_path, capsys, option, value):
    out = tmp_path / "out"
    assert main(["demo", "--out", str(out), "--method", "dvct", option, value]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("deltafield: error: " + option)
    assert not out.exists()


# -- the real scene's radiance from the photo ------------------------------------------------


def _with_photo(scene, photo):
    return dataclasses.replace(scene, background_rgb=np.asarray(photo, np.float32), render_background=False)


def _delta_and_real_emission(scene, ctx):
    with open_renderer(scene, ctx) as renderer:
        renderer.render_frame()
        images = renderer.images()
        emission = renderer.volumes.real.read_published(0)[..., 0].sum(axis=(0, 1, 2))
    return images.composite - images.background, emission, ~images.mask


def test_a_photo_of_the_model_gives_the_models_emission(ctx):
    scene = _tiny(dvct_real_bounces=1)  # as the photo: a render of the directly lit real scene
    with open_renderer(scene, ctx) as renderer:  # the demo's photo: the real scene lit directly, no bounce
        photo = np.asarray(renderer.scene.background_rgb).copy()
    model_delta, model_emission, real = _delta_and_real_emission(_with_photo(scene, photo), ctx)
    photo_delta, photo_emission, _ = _delta_and_real_emission(
        _with_photo(scene, photo).with_settings(dvct_real_radiance="photo"), ctx)
    # The photo's VPLs replace the modelled ones the camera sees, flux for flux.
    np.testing.assert_allclose(photo_emission, model_emission, rtol=0.06)  # measured 3.6 % at 320 x 240
    assert np.abs(photo_delta - model_delta)[real].sum() < 0.05 * np.abs(model_delta)[real].sum()


def test_the_photos_light_is_linear_in_the_photo(ctx):
    scene = _tiny(dvct_real_radiance="photo")
    with open_renderer(_tiny(), ctx) as renderer:
        photo = np.asarray(renderer.scene.background_rgb).copy()
    emissions = [_delta_and_real_emission(_with_photo(scene, k * photo), ctx)[1] for k in (0.0, 1.0, 2.0)]
    assert np.all(emissions[1] > emissions[0])  # the photo's light joins what the camera does not see
    np.testing.assert_allclose(emissions[2] - emissions[1], emissions[1] - emissions[0], rtol=1e-4)


def test_every_pixel_the_camera_sees_counts_as_seen(ctx):
    from deltafield.methods.photo_radiance import CameraView

    with open_renderer(_tiny(), ctx) as renderer:
        with renderer._real_scene_gbuffer("test") as gbuffer:
            view = CameraView.of(renderer, gbuffer)
    points = view.pos_id[view.real]
    assert len(points) > 100 and view.sees(points[:, :3], points[:, 3]).all()
    # the same points pushed a metre behind what the camera shows are hidden
    back = points[:, :3] + 1.0 * (points[:, :3] - renderer.scene.camera.centre_world) / np.linalg.norm(
        points[:, :3] - renderer.scene.camera.centre_world, axis=1, keepdims=True)
    assert not view.sees(back, points[:, 3]).any()


def test_photo_radiance_needs_a_photo(ctx):
    scene = _tiny(dvct_real_radiance="photo")  # the demo's background is a render of its real scene
    with pytest.raises(InputError, match="dvct_real_radiance: \"photo\" needs a photo"):
        open_renderer(scene, ctx)


def test_the_automatic_gather_follows_the_cells_on_screen():
    from deltafield.gpu.lpv import grid_for
    from deltafield.methods.dvct import MAX_GATHER_SCALE, gather_scale

    small, large = demo_scene(320, 240), demo_scene(640, 480)
    scales = [gather_scale(scene, grid_for(scene)) for scene in (small, large)]
    assert 1 <= scales[0] < scales[1] <= MAX_GATHER_SCALE  # twice the pixels a cell: a coarser gather
    assert scales[1] in (2 * scales[0], 2 * scales[0] + 1)
    assert gather_scale(small.with_settings(dvct_gather_scale=2), grid_for(small)) == 2


def test_gather_scale_on_the_command_line(cli, tmp_path):
    for value in ("auto", "8"):
        run = cli("demo", "--out", tmp_path / value, "--rsm-resolution", "64", "--lpv-resolution", "8",
                  "--dvct-gather-scale", value)
        assert run.rc == 0, run.err
    run = cli("demo", "--out", tmp_path / "bad", "--dvct-gather-scale", "3")
    assert run.rc == 2 and "--dvct-gather-scale" in run.err and not (tmp_path / "bad").exists()
