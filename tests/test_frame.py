"""Whole-frame behaviour on small scenes: exact zeros, shadow, bleeding, camera,
and the renderer interface between frames (moving O or the lights, read)."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from deltafield.methods import open_renderer
from deltafield.scene.demo import OBJECT_ALBEDO, demo_scene
from deltafield.scene.model import Camera, MeshInstance, Settings, VolumeBounds
from deltafield.scene.shapes import box_mesh
from helpers import SMALL, TINY, demo, fresh_images, render, small_demo, translation


def _floor_and_box(floor_edge_m, name, box_size_m, height_m):
    """A square floor (albedo 0.5) at y = 0 and a box of that albedo centred height_m above it."""
    from deltafield.scene.shapes import quad_mesh

    v, f = quad_mesh(floor_edge_m, floor_edge_m)
    m = np.eye(4)
    m[1, 3] = height_m
    return (MeshInstance("floor", v, f, np.eye(4), np.full(3, 0.5)),
            MeshInstance(name, *box_mesh(*box_size_m), m, np.full(3, 0.5)))


def _frame(scene, ctx):
    renderer, images = render(scene, ctx)
    return renderer, images, renderer.read("gbuffer.pos_id")


@pytest.mark.parametrize("blocked", [False, True])
def test_no_object_gives_exactly_zero_delta(ctx, blocked):
    scene = small_demo(blocked_bounce=blocked)
    scene.synthetic = []
    scene.background_rgb = np.full(scene.background_rgb.shape, 0.25, np.float32)
    renderer, images, _ = _frame(scene, ctx)
    assert np.array_equal(images.composite, images.background)
    assert not np.any(renderer.read("delta_volume")) and not np.any(renderer.read("delta_indirect_volume"))


@pytest.mark.parametrize("blocked", [False, True])
def test_object_outside_the_volume_gives_exactly_zero_delta(ctx, blocked):
    scene = small_demo(blocked_bounce=blocked)
    scene.volume = VolumeBounds(np.array([0.3, 0.0, 0.3]), np.array([0.7, 0.4, 0.7]))
    scene.background_rgb = np.full(scene.background_rgb.shape, 0.25, np.float32)
    renderer, images, _ = _frame(scene, ctx)
    real = ~images.mask
    assert np.array_equal(images.composite[real], images.background[real])
    assert not np.any(renderer.read("delta_volume")) and not np.any(renderer.read("delta_indirect_volume"))


def test_blocked_bounce_takes_light_from_the_real_surfaces_and_from_o(ctx):
    """O blocks some of the bounce between the table and the red card: with
    blocked_bounce the real pixels lose light overall, most of it near O, and O
    itself receives less of the card's red."""
    plain_scene, blocked_scene = small_demo(), small_demo(blocked_bounce=True)
    _, plain, pos_id = _frame(plain_scene, ctx)
    _, blocked, _ = _frame(blocked_scene, ctx)
    real = ~plain.mask
    change = (blocked.composite - plain.composite).mean(axis=2)
    assert change[real].sum() < 0
    centre = plain_scene.synthetic[0].object_to_world[:3, 3]
    dist = np.linalg.norm(pos_id[..., :3] - centre, axis=-1)
    near, far = real & (dist < 0.25), real & (dist > 0.5)
    assert np.abs(change[near]).mean() > 3 * np.abs(change[far]).mean()
    assert blocked.composite[plain.mask].sum() < plain.composite[plain.mask].sum()


def test_shadow_is_negative_and_bounce_is_tinted_by_the_object(ctx):
    scene = small_demo()
    renderer, images, pos_id = _frame(scene, ctx)
    delta = images.composite - images.background
    sphere = scene.synthetic[0]
    centre = sphere.object_to_world[:3, 3]
    radius = 0.1
    light = scene.lights[0].direction_world
    on_table = (np.abs(pos_id[..., 1]) < 1e-4) & (pos_id[..., 3] == 1.0) & ~images.mask
    p = pos_id[..., :3].astype(np.float64)
    # Analytic shadow: the ray from p towards the light passes through the sphere.
    to_c = centre - p
    along = to_c @ (-light)
    miss2 = np.einsum("...i,...i", to_c, to_c) - along**2
    in_shadow = on_table & (along > 0) & (miss2 < (0.8 * radius) ** 2)
    assert in_shadow.sum() > 50
    shadow_delta = delta[in_shadow].mean(axis=1)
    assert shadow_delta.mean() < 0 and np.mean(shadow_delta < 0) > 0.9
    # Lit table close to the sphere's base, outside its shadow: brighter, yellow.
    dist = np.linalg.norm(p - (centre - [0, radius, 0]), axis=-1)
    near_lit = on_table & (dist < 2 * radius) & (dist > 1.1 * radius) & (miss2 > (1.5 * radius) ** 2)
    assert near_lit.sum() > 50
    bounce = delta[near_lit].mean(axis=0)
    assert bounce[0] > 0 and bounce[1] > 0
    # O's colour: far more red and green than blue, as its albedo.
    assert bounce[2] < 0.5 * bounce[0] and OBJECT_ALBEDO[2] < 0.5 * OBJECT_ALBEDO[0]


def test_object_gets_the_cards_red_light(ctx):
    """The side of O facing the red card is redder than the side facing away."""
    scene = small_demo()
    scene.lights = []  # only the LPV could colour O now: no direct light at all
    renderer, images, pos_id = _frame(scene, ctx)
    assert not images.composite[images.coverage == 1.0].any()  # no light, no bounce: O's whole pixels black
    scene = small_demo()
    renderer, images, pos_id = _frame(scene, ctx)
    centre = scene.synthetic[0].object_to_world[:3, 3]
    side = pos_id[..., 0] - centre[0]
    obj = images.mask
    left, right = obj & (side < -0.06), obj & (side > 0.06)
    assert left.sum() > 20 and right.sum() > 20
    red_left = images.composite[left][:, 0] / np.maximum(images.composite[left][:, 1], 1e-6)
    red_right = images.composite[right][:, 0] / np.maximum(images.composite[right][:, 1], 1e-6)
    assert np.median(red_left) > np.median(red_right)


@pytest.mark.parametrize("distortion", [np.zeros(5), np.array([-0.3, 0.12, 0.001, -0.002, 0.0])])
def test_point_lands_where_cv2_projects_it(ctx, distortion):
    """A 15 mm cube's mask centroid against cv2.projectPoints (fx != fy, off-centre principal point)."""
    scene = small_demo()
    k = np.array([[210.0, 0, 93.3], [0, 190.0, 81.7], [0, 0, 1]])
    scene.camera = Camera(200, 150, k, distortion, scene.camera.world_to_camera)
    scene.background_rgb = np.zeros((150, 200, 3), np.float32)
    rng = np.random.default_rng(int(distortion[0] * -10))
    for point in rng.uniform([-0.1, 0.05, 0.0], [0.25, 0.3, 0.3], size=(3, 3)):
        verts, faces = box_mesh(0.015, 0.015, 0.015)
        m = np.eye(4)
        m[:3, 3] = point
        scene.synthetic = [MeshInstance("dot", verts, faces, m, np.ones(3))]
        scene.volume = VolumeBounds(point - 0.1, point + 0.1)
        renderer, images, _ = _frame(scene, ctx)
        jj, ii = np.nonzero(images.mask)
        assert len(ii) > 0
        rvec, _ = cv2.Rodrigues(scene.camera.world_to_camera[:3, :3])
        uv, _ = cv2.projectPoints(point.reshape(1, 1, 3), rvec, scene.camera.world_to_camera[:3, 3], k, distortion)
        assert abs(ii.mean() - uv[0, 0, 0]) < 0.5 and abs(jj.mean() - uv[0, 0, 1]) < 0.5


def test_same_input_same_output(ctx):
    scene = small_demo()
    a = _frame(scene, ctx)[1].composite
    b = _frame(scene, ctx)[1].composite
    assert np.array_equal(a, b)


def _plate_scene(steps, method, elevation_deg=50.0):
    """A 0.6 m square plate 0.15 m above a floor (albedo 0.5), a directional light."""
    from deltafield.scene.demo import look_at_world_to_camera
    from deltafield.scene.model import DirectionalLight, Scene

    floor, plate = _floor_and_box(2.0, "plate", (0.6, 0.02, 0.6), 0.15)
    e = np.radians(elevation_deg)
    travel = -np.array([np.cos(e), np.sin(e), 0.0])
    k = np.array([[100.0, 0, 49.5], [0, 100.0, 37.0], [0, 0, 1]])
    camera = Camera(100, 75, k, np.zeros(5), look_at_world_to_camera((0.0, 1.5, 0.6), (0, 0, 0)))
    lit_floor = 0.5 * 2.0 * np.sin(e) / np.pi
    # A photo well above the lit floor's radiance, so no shadow clamps at zero.
    scene = Scene(camera, np.full((75, 100, 3), 5 * lit_floor, np.float32), [floor], [plate],
                  [DirectionalLight(travel, np.full(3, 2.0))],
                  Settings.of(rsm_resolution=128, lpv_resolution=16, method=method,
                              **({"propagation_steps": steps} if method != "dr" else {})))
    # Floor points in the plate's umbra, by casting each pixel's ray onto y = 0.
    jj, ii = np.mgrid[0:75, 0:100]
    rays = np.stack([(ii - k[0, 2]) / k[0, 0], (jj - k[1, 2]) / k[1, 1], np.ones(ii.shape)], -1) \
        @ camera.world_to_camera[:3, :3]
    centre = camera.centre_world
    p = centre + rays * (-centre[1] / rays[..., 1])[..., None]
    hit = p - travel * ((0.15 - p[..., 1]) / -travel[1])[..., None]
    umbra = (np.abs(hit[..., 0]) < 0.2) & (np.abs(hit[..., 2]) < 0.2)
    return scene, umbra, lit_floor


@pytest.mark.parametrize("method", ["dlpv", "dr"])
def test_umbra_removes_the_direct_light(ctx, method):
    """Under a plate the delta is minus the lit floor's radiance, albedo E cos / pi.

    Measured here (16^3): dr 1.000; dlpv's direct delta alone (no propagation)
    0.97, after 32 steps 1.02; at 32^3 (docs/radiometry.md) 0.95 and 1.21. The
    shortfall is the trilinear lookup half a cell off the floor; the excess is
    the floor VPLs the plate removes, which had lit the floor itself through the
    2-band propagation's diffusion (self-illumination).
    """
    scene, umbra, lit_floor = _plate_scene(0, method)
    renderer, images, _ = _frame(scene, ctx)
    ratio = -(images.delta_only - images.background)[umbra].mean() / lit_floor
    assert umbra.sum() > 200
    assert abs(ratio - 1.0) < (1e-3 if method == "dr" else 0.08)
    if method == "dlpv":
        scene, umbra, lit_floor = _plate_scene(32, method)
        renderer, images, _ = _frame(scene, ctx)
        ratio = -(images.delta_only - images.background)[umbra].mean() / lit_floor
        assert 1.0 < ratio < 1.3


def _soft(scene, degrees):
    scene.lights = [dataclasses.replace(light, angular_radius_deg=degrees) for light in scene.lights]
    return scene


def test_a_soft_light_gives_the_path_tracers_penumbra(ctx, mi):
    from deltafield.reference.render import render_radiance

    deltas = {}
    for degrees in (0.0, 5.0):
        scene = _soft(demo_scene(128, 96, Settings(method="dr", rsm_resolution=512)), degrees)
        mu = render_radiance(scene, False, 32, max_depth=2)  # direct light only: the shadow
        deltas["ref", degrees] = render_radiance(scene, True, 32, max_depth=2) - mu
        scene.background_rgb, scene.render_background = mu, False
        with open_renderer(scene, ctx) as renderer:
            renderer.render_frame()
            images = renderer.images()
        deltas["gpu", degrees] = images.composite - images.background
        real = ~images.mask

    def error(a, b):
        return np.abs(a - b)[real].sum() / np.abs(a)[real].sum()

    soft_on_soft = error(deltas["ref", 5.0], deltas["gpu", 5.0])
    crisp_on_soft = error(deltas["ref", 5.0], deltas["gpu", 0.0])
    assert soft_on_soft < 0.75 * crisp_on_soft  # measured 0.087 against 0.149 at 160 x 120, 64 spp


def test_a_soft_light_keeps_the_lit_floor_and_spreads_the_shadow_edge(ctx):
    """O's shadow, E_rho - E_mu of the paired shade (what the composite adds
    onto a real receiver), under a crisp and a 4-degree light."""
    delta = {}
    for degrees in (0.0, 4.0):
        with open_renderer(_soft(demo_scene(160, 120, Settings(method="dr")), degrees), ctx) as renderer:
            renderer.render_frame()
            e_rho, e_mu = (renderer.read(name).mean(axis=2) for name in ("direct_irradiance", "direct_irradiance_mu"))
            delta[degrees] = e_rho - e_mu
            real = ~renderer.images().mask
    crisp, soft = delta[0.0], delta[4.0]
    # Far from O's shadow the delta is exactly zero, soft or crisp.
    far = real & (crisp == 0.0)
    assert np.mean(soft[far] == 0.0) > 0.8
    # Along the shadow's edge light reaches into the umbra and leaves the lit side: a penumbra,
    # which only moves light about. (e_mu: the table's light without O, the last light's.)
    lit_level = np.median(e_mu[real & (e_mu > 0.0)])
    umbra = real & (crisp < -0.9 * lit_level)
    umbra_lit = umbra & (soft > crisp + 0.05 * lit_level)
    lit_dimmed = far & (soft < -0.05 * lit_level)
    # measured 185 / 21 / 26 pixels; crisp against crisp, both would be 0
    assert umbra.sum() > 100 and umbra_lit.sum() > 10 and lit_dimmed.sum() > 10
    assert soft[real].sum() == pytest.approx(crisp[real].sum(), rel=0.03)


@pytest.mark.parametrize("degrees", [0.0, 4.0, 12.0])
def test_rho_and_mu_shaded_in_one_pass_equal_two_passes(ctx, monkeypatch, degrees):
    """The paired shade (both maps, two targets) gives each target what its own pass
    gives, bit for bit, for a hard light. For a soft one, outside the cones from
    the receivers to the disc that can meet O, both take the plain test alike
    (shade.frag.glsl): there the difference is zero, where the two separate
    percentage-closer passes leave a trace of O at a few pixels (a real blocker
    beside O's texels moves rho's penumbra estimate); elsewhere each target is
    its own pass's, bit for bit."""
    from deltafield.methods.base import Renderer

    def read(renderer):
        renderer.render_frame()
        return renderer.read("direct_irradiance"), renderer.read("direct_irradiance_mu")

    scene = _soft(demo_scene(160, 120, Settings(method="dr")), degrees)
    with open_renderer(scene, ctx) as renderer:
        paired = read(renderer)

    def one_map_at_a_time(self, light, view, maps, gbuffer, rho, mu, clear):
        for wanted, rsm, target in ((rho, maps.rho, self.direct_fbo), (mu, maps.mu, self.direct_mu_fbo)):
            if wanted:
                self.shade_pass.run(gbuffer=gbuffer, light=light, view=view, shadow_map=rsm.depth,
                                    exit_depth=rsm.exit_depth, irradiance=target, clear=clear)

    monkeypatch.setattr(Renderer, "shade", one_map_at_a_time)
    with open_renderer(scene, ctx) as renderer:
        separate = read(renderer)
    assert paired[0].any() and not np.array_equal(paired[0], paired[1])  # O's shadow is in rho's only
    if degrees == 0.0:
        assert np.array_equal(paired[0], separate[0]) and np.array_equal(paired[1], separate[1])
        return
    plain = np.any(paired[0] != separate[0], axis=-1)
    assert plain.any()  # the card's shadow, far from O's
    assert np.array_equal(paired[0][plain], paired[1][plain])
    assert np.array_equal(paired[1][~plain], separate[1][~plain])
    delta_paired, delta_separate = paired[0] - paired[1], separate[0] - separate[1]
    moved = np.any(delta_paired != delta_separate, axis=-1)
    assert np.all(delta_paired[moved] == 0.0)
    # measured: 2 pixels and 0.07 % of the delta's magnitude at 4 degrees, 28 and 0.7 % at 12
    assert moved.sum() < 60
    assert np.abs(delta_paired - delta_separate).sum() < 0.015 * np.abs(delta_separate).sum()


@pytest.mark.parametrize("degrees", [4.0, 12.0])
def test_the_soft_region_holds_every_receiver_o_changes(ctx, monkeypatch, degrees):
    """shade.py draws the soft test only within soft_region_px's screen box:
    drawn everywhere, rho's and mu's irradiance differ only inside it, and the
    box leaves out much of the screen."""
    from deltafield.gpu.passes import shade

    scene = _soft(demo_scene(160, 120, Settings(method="dr")), degrees)
    regions = []
    real_region = shade.soft_region_px

    def everywhere(*args):
        regions.append(real_region(*args))
        return None

    monkeypatch.setattr(shade, "soft_region_px", everywhere)
    with open_renderer(scene, ctx) as renderer:
        renderer.render_frame()
        e_rho, e_mu = renderer.read("direct_irradiance"), renderer.read("direct_irradiance_mu")
    (x, y, w, h), = regions
    assert 0 < w * h < 0.4 * 160 * 120  # measured 0.23 at 4 degrees, 0.31 at 12
    changed = np.any(e_rho != e_mu, axis=-1)  # read() rows: top first
    rows, cols = np.nonzero(changed)
    assert len(rows) > 100
    gl_rows = 120 - 1 - rows
    assert cols.min() >= x and cols.max() < x + w and gl_rows.min() >= y and gl_rows.max() < y + h


def test_spot_light_keeps_the_contact_shadow_of_a_small_cube(ctx):
    """A 4 cm cube on the floor under a spot 1.2 m away: the floor in its
    analytic shadow, right up to its base, loses the spot's direct light (dr).
    A spot's shadow map is perspective, its depth strongly non-linear; a bias
    in depth-buffer units spans centimetres there and had erased this shadow."""
    from deltafield.scene.demo import look_at_world_to_camera
    from deltafield.scene.model import Scene, SpotLight
    from deltafield.scene.shapes import quad_mesh

    v, f = quad_mesh(2.0, 2.0)
    floor = MeshInstance("floor", v, f, np.eye(4), np.full(3, 0.5))
    side = 0.04
    bv, bf = box_mesh(side, side, side)
    m = np.eye(4)
    m[1, 3] = side / 2
    cube = MeshInstance("cube", bv, bf, m, np.full(3, 0.5))
    light_pos = np.array([-0.85, 0.85, 0.0])
    axis = -light_pos / np.linalg.norm(light_pos)
    spot = SpotLight(light_pos, axis, np.full(3, 2.0), 20.0, 30.0)
    k = np.array([[400.0, 0, 79.5], [0, 400.0, 59.5], [0, 0, 1]])
    camera = Camera(160, 120, k, np.zeros(5), look_at_world_to_camera((0.05, 0.5, 0.15), (0.05, 0.0, 0.0)))
    scene = Scene(camera, np.full((120, 160, 3), 1.0, np.float32), [floor], [cube], [spot],
                  Settings(rsm_resolution=512, lpv_resolution=16, method="dr"))
    renderer, images, pos_id = _frame(scene, ctx)
    p = pos_id[..., :3].astype(np.float64)
    on_floor = (np.abs(p[..., 1]) < 1e-4) & (pos_id[..., 3] > 0) & ~images.mask
    # Analytic shadow: the segment from p to the light crosses the cube shrunk by
    # 20 % (away from the penumbra of the map's texels).
    to_light = light_pos - p
    lo, hi = np.array([-0.4, 0.1, -0.4]) * side, np.array([0.4, 0.9, 0.4]) * side
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = (lo - p) / to_light, (hi - p) / to_light
    t_near = np.minimum(t0, t1).max(axis=-1)
    t_far = np.maximum(t0, t1).min(axis=-1)
    umbra = on_floor & (t_near < t_far) & (t_far > 0) & (t_near < 1)
    near_base = umbra & (np.abs(p[..., 0]) < side)  # within 2 cm of the cube's side
    assert near_base.sum() > 20
    d = p - light_pos
    r2 = np.einsum("...i,...i", d, d)
    cos_in = -d[..., 1] / np.sqrt(r2)
    lit = 0.5 / np.pi * 2.0 * cos_in / r2  # albedo / pi * I cos / r^2 (well inside the inner cone)
    ratio = -(images.delta_only - images.background).mean(axis=2)[umbra] / lit[umbra]
    assert np.all(ratio > 0.9) and ratio.mean() > 0.97


@pytest.mark.parametrize("elevation_deg", [10.0, 30.0, 60.0])
def test_no_shadow_acne_on_the_lit_side_of_the_sphere(ctx, elevation_deg):
    """The demo's sphere is convex: every pixel whose (smooth, analytic) normal faces
    the light (cos > 0.05) receives E cos in full from its shadow-mapped direct light."""
    scene = demo(320, 240, SMALL, rsm_resolution=512)
    light = scene.lights[0]
    azimuth = np.arctan2(light.direction_world[2], light.direction_world[0])
    e = np.radians(elevation_deg)
    travel = np.array([np.cos(e) * np.cos(azimuth), -np.sin(e), np.cos(e) * np.sin(azimuth)])
    scene.lights[0] = dataclasses.replace(light, direction_world=travel)
    renderer, images, pos_id = _frame(scene, ctx)
    irradiance = renderer.read("direct_irradiance").mean(axis=-1)
    normal = renderer.read("gbuffer.normal")[..., :3]
    cos_in = normal @ -travel
    sphere_id = len(scene.real) + 1
    lit = (pos_id[..., 3] == sphere_id) & (cos_in > 0.05)
    assert lit.sum() > 500
    visibility = irradiance[lit] / (np.mean(light.irradiance_w_m2) * cos_in[lit])
    assert visibility.min() > 0.999, f"{np.mean(visibility < 0.95):.4f} of the lit pixels in shadow"


# -- the renderer between frames ---------------------------------------------------------


@pytest.mark.parametrize("method", ["dlpv", "dir", "dvct"])
def test_moving_the_object_renders_as_a_fresh_renderer_does(ctx, method):
    """set_synthetic (O moved) then a frame equals a new renderer of the moved scene,
    bit for bit; the caller's scene is not changed."""
    scene = demo(80, 60, TINY, method=method)
    moved = [m.with_transform(np.asarray(m.object_to_world) @ translation([0.05, 0.0, -0.03]))
             for m in scene.synthetic]
    with open_renderer(scene, ctx) as renderer:
        renderer.render_frame()
        before = renderer.images().composite
        renderer.set_synthetic(moved)
        renderer.render_frame()
        after = renderer.images()
    expected = fresh_images(dataclasses.replace(scene, synthetic=moved), ctx)
    assert np.array_equal(after.composite, expected.composite)
    assert np.array_equal(after.mask, expected.mask)
    assert np.array_equal(after.volume_dc, expected.volume_dc)
    assert after.volume_dc.any() == (method != "dir")  # dir has no volume
    assert not np.array_equal(after.composite, before)
    assert scene.synthetic[0] is not moved[0] and np.array_equal(
        scene.synthetic[0].object_to_world, demo(80, 60, TINY, method=method).synthetic[0].object_to_world)


def test_moving_the_lights_renders_as_a_fresh_renderer_does(ctx):
    scene = demo(80, 60, TINY, method="dlpv_sm")
    light = scene.lights[0]
    turned = [dataclasses.replace(light, direction_world=np.array([0.4, -0.8, 0.3]))]
    with open_renderer(scene, ctx) as renderer:
        renderer.set_lights(turned)
        renderer.render_frame()
        got = renderer.images()
    want = fresh_images(dataclasses.replace(scene, lights=turned), ctx)
    # The photo is a render of the real scene: it follows the light too.
    assert np.array_equal(got.background, want.background)
    assert np.array_equal(got.composite, want.composite)
    assert scene.lights[0] is light


def test_read_names_what_it_offers(ctx):
    with open_renderer(demo(80, 60, TINY, method="dr"), ctx) as renderer:
        renderer.render_frame()
        assert renderer.read("gbuffer.pos_id").shape == (60, 80, 4)
        assert "delta_volume" not in renderer.readable()
        with pytest.raises(KeyError, match="gbuffer.pos_id"):
            renderer.read("delta_volume")
    with open_renderer(demo(80, 60, TINY, method="dlpv"), ctx) as renderer:
        renderer.render_frame()
        assert renderer.read("delta_volume").shape == (8, 8, 8, 3, 4)
        assert np.any(renderer.read("delta_volume"))


def test_a_far_wide_spots_map_covers_the_volume_not_its_whole_cone():
    """A 60-degree spot 4 m from a 0.3 m volume: its map spans the volume's angle
    (every corner inside it, texels a few times finer than the whole cone's),
    and falls back to the whole cone where the volume is not all ahead of it."""
    from deltafield.gpu.lightview import spot_view
    from deltafield.scene.model import SpotLight

    lo, hi = np.array([-0.15, 0.0, -0.15]), np.array([0.15, 0.3, 0.15])
    spot = SpotLight(np.array([0.0, 4.0, 1.0]), np.array([0.0, -4.0, -1.0]) / np.hypot(4.0, 1.0),
                     np.ones(3), 50.0, 60.0)
    view = spot_view(spot, lo, hi, lo, hi, 256)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    clip = np.c_[corners, np.ones(8)] @ view.view_proj.T
    ndc = clip[:, :2] / clip[:, 3:4]
    assert np.abs(ndc).max() == pytest.approx(1.0, abs=1e-9)  # the widest corner on the map's edge
    assert view.texel_tan_size < 0.2 * 2.0 * np.tan(np.radians(60.0)) / 256
    inside = SpotLight(np.array([0.0, 0.1, 0.0]), np.array([0.0, -1.0, 0.0]), np.ones(3), 50.0, 60.0)
    assert spot_view(inside, lo, hi, lo, hi, 256).texel_tan_size == pytest.approx(2.0 * np.tan(np.radians(60.0)) / 256)


def test_a_thin_blocker_under_a_wide_light_leaves_no_hard_line(ctx):
    """A 4 mm rod 20 cm above the floor under a 20-degree light from straight above
    hides about 4 % of the light's disc from the floor beneath it. The soft test's
    16 blocker taps spread over a disc centimetres wide and all miss the rod at
    most receivers; those once took the plain test, a black line 4 mm wide under
    the rod. The receiver's own texel now counts as a blocker candidate."""
    from deltafield.scene.demo import look_at_world_to_camera
    from deltafield.scene.model import DirectionalLight, Scene

    floor, rod = _floor_and_box(1.0, "rod", (0.3, 0.004, 0.004), 0.2)
    light = DirectionalLight(np.array([0.0, -1.0, 0.0]), np.full(3, 3.0), 20.0)
    k = np.array([[300.0, 0, 79.5], [0, 300.0, 59.5], [0, 0, 1]])
    camera = Camera(160, 120, k, np.zeros(5), look_at_world_to_camera((0.0, 0.6, 0.25), (0.0, 0.0, 0.0)))
    scene = Scene(camera, np.full((120, 160, 3), 1.0, np.float32), [floor], [rod], [light],
                  Settings(rsm_resolution=512, lpv_resolution=16, method="dr"))
    renderer, images, pos_id = _frame(scene, ctx)
    p = pos_id[..., :3]
    under = (np.abs(p[..., 1]) < 1e-4) & (pos_id[..., 3] == 1) & (np.abs(p[..., 2]) < 0.004) \
        & (np.abs(p[..., 0]) < 0.1) & ~images.mask
    assert under.sum() > 10
    e_rho, e_mu = renderer.read("direct_irradiance")[..., 0], renderer.read("direct_irradiance_mu")[..., 0]
    assert (e_mu[under] > 0).all()
    assert (e_rho[under] / e_mu[under]).min() > 0.8


def _disc_visibility(points, box_lo, box_hi, towards_light, radius_deg, n=1024):
    """Exact share of a disc light's cosine-weighted irradiance that reaches each of
    ``points`` (N, 3) past an axis-aligned box: rays over the disc (a spiral of equal
    solid angles) against its slabs. The oracle of the soft test."""
    w = np.asarray(towards_light, np.float64) / np.linalg.norm(towards_light)
    a = np.cross(w, [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(w, a)
    i = np.arange(n) + 0.5
    c = 1.0 - (1.0 - np.cos(np.radians(radius_deg))) * i / n
    s, phi = np.sqrt(1.0 - c * c), i * 2.39996323
    d = c[:, None] * w + s[:, None] * (np.cos(phi)[:, None] * a + np.sin(phi)[:, None] * b)
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = (box_lo[None, None] - points[:, None]) / d[None]
        t1 = (box_hi[None, None] - points[:, None]) / d[None]
    near = np.nanmax(np.minimum(t0, t1), axis=-1)
    far = np.nanmin(np.maximum(t0, t1), axis=-1)
    blocked = (far >= np.maximum(near, 0.0))
    cos = np.maximum(d[:, 1], 0.0)
    return ((~blocked) * cos[None]).sum(axis=1) / cos.sum()


def test_a_thick_blockers_soft_shadow_follows_the_ray_cast_disc(ctx):
    """A 10 cm wide, 20 cm tall box on the floor under a 20-degree light 30 degrees up.
    The shadow map's first surface is the box's far side, facing the light, 10 cm
    farther from the floor behind it than the side nearest it: a penumbra grown from
    the first surface let light far into the umbra. Along the shadow's middle, in
    3 cm steps from the box's near side, against the disc ray-cast at the floor's
    pixels: measured mean 0.091 off with the blockers' distance from the middle of
    the first surface and the exit (rsm.py), 0.189 from the first surface alone
    (0.04 from the exit alone, which is too near for a sphere's outline)."""
    from deltafield.scene.demo import look_at_world_to_camera
    from deltafield.scene.model import DirectionalLight, Scene

    floor, box = _floor_and_box(2.0, "box", (0.1, 0.2, 0.1), 0.1)
    e = np.radians(30.0)
    travel = -np.array([np.cos(e), np.sin(e), 0.0])
    light = DirectionalLight(travel, np.full(3, 2.0), 20.0)
    k = np.array([[220.0, 0, 79.5], [0, 220.0, 59.5], [0, 0, 1]])
    camera = Camera(160, 120, k, np.zeros(5), look_at_world_to_camera((-0.25, 0.7, 0.45), (-0.25, 0.0, 0.0)))
    scene = Scene(camera, np.full((120, 160, 3), 1.0, np.float32), [floor], [box], [light],
                  Settings(rsm_resolution=512, lpv_resolution=16, method="dr"))
    renderer, images, pos_id = _frame(scene, ctx)
    p = pos_id[..., :3]
    middle = (pos_id[..., 3] == 1) & ~images.mask & (np.abs(p[..., 2]) < 0.02)
    e_rho, e_mu = renderer.read("direct_irradiance")[..., 0], renderer.read("direct_irradiance_mu")[..., 0]
    rendered, exact = [], []
    for x0 in np.arange(-0.07, -0.31, -0.03):
        step = middle & (p[..., 0] <= x0) & (p[..., 0] > x0 - 0.03)
        assert step.sum() > 50
        rendered.append(float((e_rho[step] / e_mu[step]).mean()))
        exact.append(float(_disc_visibility(p[step].astype(np.float64), np.array([-0.05, 0.0, -0.05]),
                                            np.array([0.05, 0.2, 0.05]), -travel, 20.0).mean()))
    assert exact[0] < 0.01 and exact[-1] > 0.5  # from the umbra out into the penumbra
    assert np.all(np.diff(rendered) > 0)  # lighter with every step away
    assert np.abs(np.subtract(rendered, exact)).mean() < 0.12
