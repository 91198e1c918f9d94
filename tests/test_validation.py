"""Camera, units and the delta against the path-traced validation scenes.

../shared/validation holds two synthetic-real scenes with Mitsuba answers (max depth
3). These tests pin what docs/radiometry.md reports, with some room for drift.
"""

from __future__ import annotations

import numpy as np
import pytest

from deltafield.scene.gtjson import load_gt_scene
from helpers import VALIDATION, needs_shared, render

SCENES = ["public_bunny_corner", "public_teapot_desk"]
pytestmark = needs_shared(f"validation/{SCENES[0]}/gt.npz")


def _run(ctx, name, **settings):
    scene = load_gt_scene(VALIDATION / name / "scene.json", background="mu")
    if settings:
        scene = scene.with_settings(**settings)
    gt = np.load(VALIDATION / name / "gt.npz")
    renderer, images = render(scene, ctx)
    return renderer, images, gt


def _delta_error(images, gt):
    real = gt["mask"] == 0
    ref = gt["rho"] - gt["mu"]
    ours = images.composite - images.background
    return float(np.abs(ours - ref)[real].sum() / np.abs(ref)[real].sum())


@pytest.mark.parametrize("name", SCENES)
def test_camera_and_units_match_the_path_tracer(ctx, name):
    renderer, images, gt = _run(ctx, name, rsm_resolution=256, lpv_resolution=16)
    ours, theirs = images.mask, gt["mask"] > 0
    assert (ours & theirs).sum() / (ours | theirs).sum() > 0.93
    # Our render of the real scene alone is its direct light; the path tracer's mu
    # holds one bounce more, so on lit real pixels ours is a little darker.
    direct = renderer.render_real_scene()
    lit = (gt["mask"] == 0) & (gt["mu"].mean(axis=2) > 0.05)
    ratio = np.median(direct[lit].mean(axis=1) / gt["mu"][lit].mean(axis=1))
    assert 0.75 < ratio < 0.95


@pytest.mark.parametrize("name,dr_max,dlpv_max", [(SCENES[0], 0.95, 1.1), (SCENES[1], 0.8, 1.45)])
def test_delta_error_against_the_path_tracer(ctx, name, dr_max, dlpv_max):
    """Measured at the paper's settings: dr 0.92 / 0.72, dlpv 1.00 / 1.31 (docs/radiometry.md)."""
    _, images, gt = _run(ctx, name, method="dr")
    assert _delta_error(images, gt) < dr_max
    _, images, gt = _run(ctx, name)
    error = _delta_error(images, gt)
    assert error < dlpv_max
    # and the DLPV's delta darkens where the path tracer's does
    real = gt["mask"] == 0
    ref = (gt["rho"] - gt["mu"]).mean(axis=2)
    ours = (images.composite - images.background).mean(axis=2)
    dark = real & (ref < -0.2)
    assert dark.sum() > 100 and np.mean(ours[dark] < 0) > 0.9
