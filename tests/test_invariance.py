"""Physics invariances of the renderer on the demo scene, none of them tuned for.

SI units and no per-scene factor mean: scaling every length (a spot's intensity by s^2,
which keeps its irradiance) or moving, or turning, the whole scene with its camera
changes nothing but rasterisation; the delta is linear in the light; an O that takes
no part has no delta; a spot's light falls as 1/d^2. Three checks below held only
after fixes they found (metre constants in the volume's and the spot map's fit, and
the volume's snap on round numbers).

A default volume's snapped origin can land on a cell boundary for round numbers (the
demo's does in y); the render checks use ``volume_scale = 4.1`` to stay off that
edge, and compare whole images by their relative L1 difference.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from deltafield.gpu.lightview import spot_view
from deltafield.gpu.lpv import grid_for, scene_bounds
from deltafield.methods import method_names
from deltafield.scene.model import DirectionalLight, SpotLight, VolumeBounds
from helpers import demo, fresh_images, translation

W, H = 96, 72
SETTINGS = {"rsm_resolution": 128, "lpv_resolution": 16, "volume_scale": 4.1}
METHODS = ("dvct", "dr", "dlpv")
SPHERE_CENTRE_WORLD = np.array([-0.07, 0.1, 0.02])  # the demo's O (scene/demo.py)


def scene_of(method: str, **overrides):
    return demo(W, H, {**SETTINGS, "method": method, **overrides})


def rotation_y(deg: float) -> np.ndarray:
    a = np.radians(deg)
    m = np.eye(4)
    m[0, 0] = m[2, 2] = np.cos(a)
    m[0, 2], m[2, 0] = np.sin(a), -np.sin(a)
    return m


def transformed(scene, world_from_world: np.ndarray, scale: float = 1.0):
    """The whole scene (meshes, camera, lights) moved by a similarity transform whose
    linear part is ``scale`` times a rotation; a spot's intensity times scale^2."""
    m = np.asarray(world_from_world, dtype=np.float64)
    rotation = m[:3, :3] / scale
    # p_cam = R p + t seen from the moved world: the pinhole image is the same when the
    # camera frame is scaled with the world, and the pose stays rigid.
    world_to_camera = np.diag([scale, scale, scale, 1.0]) @ scene.camera.world_to_camera @ np.linalg.inv(m)
    lights = []
    for light in scene.lights:
        if isinstance(light, DirectionalLight):
            lights.append(dataclasses.replace(light, direction_world=rotation @ light.direction_world))
        else:
            lights.append(dataclasses.replace(light, position_world=(m @ np.r_[light.position_world, 1.0])[:3],
                                              direction_world=rotation @ light.direction_world,
                                              intensity_w_sr=light.intensity_w_sr * scale ** 2))
    volume = None if scene.volume is None else VolumeBounds(
        *(m[:3, :3] @ corner + m[:3, 3] for corner in (scene.volume.min_world, scene.volume.max_world)))
    return dataclasses.replace(
        scene, camera=dataclasses.replace(scene.camera, world_to_camera=world_to_camera),
        real=[mesh.with_transform(m @ mesh.object_to_world) for mesh in scene.real],
        synthetic=[mesh.with_transform(m @ mesh.object_to_world) for mesh in scene.synthetic],
        lights=lights, volume=volume)


def with_spot(scene, distance_factor: float = 1.0):
    """The demo lit by one spot aimed at O from the front right, ``distance_factor``
    times 1.07 m away, with intensity times its square (the same irradiance at O)."""
    pos = SPHERE_CENTRE_WORLD + distance_factor * np.array([0.55, 0.7, 0.6])
    axis = (SPHERE_CENTRE_WORLD - pos) / np.linalg.norm(SPHERE_CENTRE_WORLD - pos)
    spot = SpotLight(pos, axis, np.full(3, 1.5 * distance_factor ** 2), 30.0, 40.0)
    return dataclasses.replace(scene, lights=[spot])


def delta(images) -> np.ndarray:
    """The delta on the real surfaces (those O hides included): delta_only minus the photo."""
    return images.delta_only - images.background


def relative_l1(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).sum() / np.abs(b).sum())


def box_about_default_grid(scene) -> VolumeBounds:
    """An explicit volume: the default grid's cube moved 0.3 cells, off every cell edge."""
    grid = grid_for(scene)
    lo = grid.origin_world + 0.3 * grid.cell_size_m
    return VolumeBounds(lo, lo + grid.cell_size_m * grid.resolution)


# -- 1. uniform scale ----------------------------------------------------------------------

@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("scale", [0.001, 0.01, 100.0])
@pytest.mark.parametrize("light", ["directional", "spot"])
def test_scaling_every_length_keeps_the_delta(ctx, method, scale, light):
    # Measured at 160x120 (rsm 256, lpv 32): relative L1 of the delta 1e-6 (dr, dlpv),
    # 2e-4 (dvct), for s from 0.01 to 1e4; 0.001 held only after the fixes below.
    base = scene_of(method) if light == "directional" else with_spot(scene_of(method))
    reference = fresh_images(base, ctx)
    scaled = fresh_images(transformed(base, np.diag([scale, scale, scale, 1.0]), scale), ctx)
    assert np.isfinite(scaled.composite).all()
    assert relative_l1(delta(scaled), delta(reference)) < 2e-3
    assert relative_l1(scaled.composite, reference.composite) < 2e-3


# Once gpu/lpv.py floored O's extent at 1 mm: a sub-millimetre O got a larger volume than its scaled one.
def test_a_sub_millimetre_scene_gets_the_scaled_volume():
    base = scene_of("dr")
    scale = 1e-3
    grid, small = grid_for(base), grid_for(transformed(base, np.diag([scale, scale, scale, 1.0]), scale))
    assert small.cell_size_m == pytest.approx(scale * grid.cell_size_m, rel=1e-9)


# Once spot_view floored its near and far planes in metres (1 mm, 1 cm): a spot a millimetre from the
# scene had it clipped from its map.
def test_a_spot_a_millimetre_from_the_scene_keeps_the_scene_in_its_map():
    scale = 1e-3
    scene = transformed(with_spot(scene_of("dr")), np.diag([scale, scale, scale, 1.0]), scale)
    spot = scene.lights[0]
    lo, hi = scene_bounds(scene)
    view = spot_view(spot, lo, hi, lo, hi, 128)
    vertices = np.concatenate([mesh.vertices_world for mesh in scene.real + scene.synthetic])
    clip = np.c_[vertices, np.ones(len(vertices))] @ view.view_proj.T
    ahead = clip[:, 3] > 0.0
    assert (clip[ahead, 2] >= -clip[ahead, 3]).all()  # nothing in front of the spot is nearer than its near plane


# The demo's volume corner is exactly -12 cells in y: without the snap's millionth of a cell, every
# length times 10 moved the volume by a whole cell (8.7 % (L2) of dr's delta at 160x120).
def test_the_volume_snap_does_not_flip_on_rounding():
    base = demo(W, H, {"method": "dr"})  # the default volume_scale, 4
    scale = 10.0
    grid, scaled = grid_for(base), grid_for(transformed(base, np.diag([scale, scale, scale, 1.0]), scale))
    np.testing.assert_allclose(scaled.origin_world / scale, grid.origin_world, atol=1e-9)


# -- 2. far from the origin ------------------------------------------------------------------

@pytest.mark.parametrize("method", METHODS)
def test_a_kilometre_from_the_origin_the_delta_holds(ctx, method):
    # By whole cells, so that the snapped volume keeps its place on the scene. Measured
    # (relative L1 of the delta, 160x120): 3e-5 at 10 m, 1e-4 at 100 m, 1.4e-3 to 3e-3
    # at 1 km, 3e-2 at 10 km, 0.11 to 0.15 at 100 km (float32 world positions: shadow acne).
    base = scene_of(method)
    cell = grid_for(base).cell_size_m
    reference = fresh_images(base, ctx)
    far = fresh_images(transformed(base, translation([round(1000.0 / cell) * cell, 0.0, 0.0])), ctx)
    assert relative_l1(delta(far), delta(reference)) < 1e-2


# -- 3. rotation -----------------------------------------------------------------------------

@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("deg", [90.0, 180.0])
def test_a_quarter_turn_about_the_volumes_axis_keeps_the_delta(ctx, method, deg):
    # About the vertical through the volume's centre, the volume given, so the grid maps
    # onto itself. dr and dlpv: 1e-6. dvct is not invariant: 8.5% (L1) here, 1.3-2% at
    # 160x120 with 32 cells, the same with dvct_real_bounces = 1 or dvct_gather_scale = 1;
    # suspected: its cones about a floor's normal take their tangent from world x
    # (gpu/common/cones.glsl: tangent_frame) and the Fibonacci set has no quarter-turn
    # symmetry, so the floor's cones do not turn with the scene. The bound catches worse.
    base = scene_of(method)
    base = dataclasses.replace(base, volume=box_about_default_grid(base))
    grid = grid_for(base)  # snapped: its centre is not the box's
    centre = grid.origin_world + 0.5 * grid.cell_size_m * grid.resolution
    turn = translation([centre[0], 0.0, centre[2]]) @ rotation_y(deg) @ translation([-centre[0], 0.0, -centre[2]])
    turned = dataclasses.replace(transformed(base, turn), volume=base.volume)  # the same box
    assert np.allclose(grid_for(turned).origin_world, grid.origin_world, atol=1e-12)
    reference, rotated = fresh_images(base, ctx), fresh_images(turned, ctx)
    assert relative_l1(delta(rotated), delta(reference)) < (0.12 if method == "dvct" else 1e-4)


# -- 4. no delta without O -------------------------------------------------------------------

def _o_moved(scene, offset):
    return dataclasses.replace(scene, synthetic=[m.with_transform(translation(offset) @ m.object_to_world)
                                                 for m in scene.synthetic])


@pytest.mark.parametrize("method", method_names())
@pytest.mark.parametrize("case", ["far_away", "outside_the_volume", "removed"])
def test_an_o_that_takes_no_part_has_no_delta(ctx, method, case):
    base = scene_of(method)
    scene = {
        "far_away": lambda: _o_moved(base, [1e3, 0.0, 1e3]),
        "outside_the_volume": lambda: dataclasses.replace(_o_moved(base, [3.0, 0.0, 3.0]),
                                                          volume=box_about_default_grid(base)),
        "removed": lambda: dataclasses.replace(base, synthetic=[]),
    }[case]()
    images = fresh_images(scene, ctx)
    assert not images.mask.any()
    assert np.array_equal(images.delta_only, images.background)
    assert np.array_equal(images.composite, images.background)


# -- 5. linearity ----------------------------------------------------------------------------

def _lights_times(scene, factor):
    return dataclasses.replace(scene, lights=[
        dataclasses.replace(light, irradiance_w_m2=light.irradiance_w_m2 * factor)
        if isinstance(light, DirectionalLight) else
        dataclasses.replace(light, intensity_w_sr=light.intensity_w_sr * factor) for light in scene.lights])


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("photo", ["rendered", "grey"])
def test_the_delta_is_linear_in_the_light(ctx, method, photo):
    # Measured: bit-identical for x2 (a power of two), 3e-7 relative for x3.
    base = scene_of(method)
    if photo == "grey":
        base = dataclasses.replace(base, render_background=False, background_rgb=np.full_like(base.background_rgb, 0.5))
    brighter = _lights_times(base, 3.0)
    if photo == "grey":
        brighter = dataclasses.replace(brighter, background_rgb=base.background_rgb * 3.0)
    one, three = fresh_images(base, ctx), fresh_images(brighter, ctx)
    np.testing.assert_allclose(delta(three), 3.0 * delta(one), rtol=0, atol=1e-5 * np.abs(delta(one)).max())
    np.testing.assert_allclose(three.composite, 3.0 * one.composite, rtol=0, atol=1e-5 * one.composite.max())


@pytest.mark.parametrize("method", METHODS)
def test_a_black_o_keeps_its_shadow_and_loses_its_bounce(ctx, method):
    base = scene_of(method)
    black = dataclasses.replace(base, synthetic=[dataclasses.replace(m, albedo_rgb=np.zeros(3))
                                                 for m in base.synthetic])
    lit, dark = delta(fresh_images(base, ctx)), delta(fresh_images(black, ctx))
    positive = np.maximum(dark, 0.0).sum() / max(np.maximum(lit, 0.0).sum(), 1.0)
    print(f"{method}: positive delta of a black O / of the lit one = {positive:.2e}")
    assert positive < (3e-2 if method == "dlpv" else 2e-3)  # dlpv's SH ringing: 1.5e-2 at 16 cells
    assert np.minimum(dark, 0.0).sum() <= np.minimum(lit, 0.0).sum() < 0.0  # the shadow remains (or deepens)
    if method == "dr":  # no bounce at all: the same delta
        assert np.array_equal(dark, lit)


# -- 6. a spot's inverse-square law ------------------------------------------------------------

@pytest.mark.parametrize("method", ["dr", "dvct"])
@pytest.mark.parametrize("distance_factor", [1.0, 2.0])
def test_a_spots_direct_light_and_shadow_follow_the_inverse_square_law(ctx, method, distance_factor):
    from deltafield.methods import open_renderer

    # A grey photo brighter than the render, so that no shadow is clamped at zero radiance.
    scene = dataclasses.replace(with_spot(scene_of(method), distance_factor), render_background=False,
                                background_rgb=np.full((H, W, 3), 2.0, np.float32))
    with open_renderer(scene, ctx) as renderer:
        renderer.render_frame()
        images = renderer.images()
        pos_id = renderer.read("gbuffer.pos_id").astype(np.float64)
        normal = renderer.read("gbuffer.normal")[..., :3].astype(np.float64)
        albedo = renderer.read("gbuffer.albedo")[..., 0]
        e_mu = renderer.read("direct_irradiance_mu")[..., 0]
        e_rho = renderer.read("direct_irradiance")[..., 0]
    spot = scene.lights[0]
    to_point = pos_id[..., :3] - spot.position_world
    r2 = (to_point ** 2).sum(-1)
    travel = to_point / np.sqrt(r2)[..., None]
    angle_deg = np.degrees(np.arccos(np.clip(travel @ spot.direction_world, -1.0, 1.0)))
    falloff = np.clip((spot.outer_deg - angle_deg) / (spot.outer_deg - spot.inner_deg), 0.0, 1.0)
    e_analytic = spot.intensity_w_sr[0] * falloff * np.abs((normal * travel).sum(-1)) / r2
    real = (pos_id[..., 3] > 0.5) & (pos_id[..., 3] < len(scene.real) + 0.5)
    lit_mu = real & (e_mu > 0.5 * e_analytic) & (e_analytic > 0.02 * e_analytic.max())
    assert lit_mu.sum() > 1000
    # Per pixel to 1e-7, but where the card's own shadow edge filters in: 98% of them within 0.5%.
    ratio = e_mu[lit_mu] / e_analytic[lit_mu]
    assert np.median(ratio) == pytest.approx(1.0, abs=1e-4)
    assert np.mean(np.abs(ratio - 1.0) < 5e-3) > 0.98
    # In O's shadow core dr's delta is all of mu's direct light there, -albedo E / pi
    # (the photo's grid is the G-buffer's: the demo's camera has no distortion); dvct's
    # adds the real bounce O blocks there (a few per cent more negative).
    core = lit_mu & (e_rho < 0.02 * e_mu) & ~images.mask
    assert core.sum() > 20
    expected = -albedo[core] * e_analytic[core] / np.pi
    share = np.median(delta(images)[core][:, 0] / expected)
    print(f"{method} at {distance_factor:g} x 1.07 m: shadow core delta / (-albedo E / pi) = {share:.4f}")
    if method == "dr":
        assert share == pytest.approx(1.0, abs=5e-3)
    else:
        assert 1.0 - 5e-3 < share < 1.15
