"""O's antialiased edges (gpu/passes/coverage.py, the composite's blend): the
coverage against the share of a supersampled mask, the silhouette against a
16-sample render of the same frame, the delta on the real part of a partly
covered pixel, one sample as the plain centre test, mask.png in 8 bits, and
the setting's bad values."""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from deltafield.api import render_files
from deltafield.gpu.passes.coverage import sample_layout
from deltafield.methods import open_renderer
from helpers import demo, write_toml

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))

W, H = 96, 72
SETTINGS = {"method": "dr", "rsm_resolution": 256, "lpv_resolution": 8}


def _images(ctx, width=W, height=H, **settings):
    with open_renderer(demo(width, height, SETTINGS, grey=0.5, **settings), ctx) as renderer:
        renderer.render_frame()
        return renderer.images()


def test_sample_layout_multisamples_what_the_gl_holds_and_refines_the_grid_for_the_rest():
    assert sample_layout(16, 4) == (4, 2) and sample_layout(4, 4) == (4, 1) and sample_layout(16, 16) == (16, 1)
    assert sample_layout(8, 4) == (4, 2) and sample_layout(16, 1) == (1, 4) and sample_layout(2, 8) == (2, 1)


def test_coverage_is_os_share_of_each_pixel(ctx):
    """Against the share of O's pixels in a render at 8x the side (64 centres a pixel)."""
    fine = _images(ctx, 8 * W, 8 * H, coverage_samples=1).mask.reshape(H, 8, W, 8).mean(axis=(1, 3))
    coverage = _images(ctx, coverage_samples=16).coverage
    assert coverage.min() >= 0.0 and coverage.max() <= 1.0
    edge = (fine > 0.0) & (fine < 1.0)
    assert edge.sum() > 30 and len(np.unique(np.round(coverage[edge] * 16))) >= 8  # levels, not a staircase
    assert np.abs(coverage - fine)[edge].mean() < 0.06  # 16 samples: steps of 1/16
    assert np.all(coverage[fine == 0.0] < 0.2) and np.all(coverage[fine == 1.0] > 0.8)


def test_the_silhouette_is_within_a_third_of_one_samples_error_against_16_samples(ctx):
    from edge_error import silhouette_errors

    result = silhouette_errors(2 * W, 2 * H, "dr", [1, 16], ctx=ctx)
    errors = result["errors"]
    assert result["band_pixels"] > 30
    assert errors[16] <= errors[1] / 3, errors


def test_the_delta_applies_to_the_real_part_of_a_partly_covered_pixel(ctx):
    """composite - no_illumination is the real part's delta: (1 - c) times what
    the same pixel gets without antialiasing, where its centre is real."""
    aa, plain = _images(ctx, coverage_samples=16), _images(ctx, coverage_samples=1)
    c = aa.coverage[..., None]
    partly = (~aa.mask) & (aa.coverage > 0.0) & (aa.coverage < 1.0)
    delta_aa = aa.composite - aa.no_illumination
    delta_plain = plain.composite - plain.no_illumination
    assert partly.sum() > 10
    np.testing.assert_allclose(delta_aa[partly], ((1.0 - c) * delta_plain)[partly], atol=2e-6)
    # away from O's edges, the two are the same image
    away = (aa.coverage == 0.0) | (aa.coverage == 1.0)
    away &= cv2.erode(away.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    np.testing.assert_array_equal(aa.composite[away & ~aa.mask], plain.composite[away & ~aa.mask])


def test_one_sample_is_the_plain_centre_test_and_mask_png_holds_the_coverage(ctx):
    plain = _images(ctx, coverage_samples=1)
    np.testing.assert_array_equal(plain.coverage, plain.mask.astype(np.float32))
    files = render_files(demo(W, H, SETTINGS, grey=0.5), ctx)
    mask = cv2.imdecode(np.frombuffer(files["mask.png"], np.uint8), cv2.IMREAD_UNCHANGED)
    assert mask.dtype == np.uint8 and mask.shape == (H, W)
    partial = (mask > 0) & (mask < 255)
    assert partial.sum() > 10 and np.all((mask == 255) <= plain.mask)


@pytest.mark.parametrize("value", [3, 0, 32, "16", 16.0, True])
def test_coverage_samples_out_of_its_choices_is_one_line(cli, tmp_path, value):
    doc = {"camera": {"width": 32, "height": 24, "intrinsics": {"fx": 30.0, "fy": 30.0, "cx": 15.5, "cy": 11.5},
                      "world_to_camera": [[1.0, 0.0, 0.0, 0.0], [0.0, -0.8, 0.6, 0.0], [0.0, -0.6, -0.8, 1.0],
                                          [0.0, 0.0, 0.0, 1.0]]},
           "background": {"render_real_scene": True}, "real": [{"shape": "quad", "size": [1.0, 1.0]}],
           "synthetic": [{"shape": "box", "size": [0.1, 0.1, 0.1]}],
           "lights": [{"type": "directional", "direction": [0.0, -1.0, 0.0], "irradiance": [1.0, 1.0, 1.0]}],
           "settings": {"coverage_samples": value}}
    path = write_toml(tmp_path, doc)
    run = cli("render", path, "--out", tmp_path / "out")
    assert run.rc == 2 and len(run.err_lines) == 1
    assert run.err_lines[0].startswith(f"deltafield: error: {path}:") and "settings.coverage_samples" in run.err_lines[0]
    assert not (tmp_path / "out").exists()


def test_layers_exr_holds_the_plate_the_delta_and_os_float_alpha(ctx, tmp_path):
    import OpenEXR

    scene = demo(W, H, SETTINGS, grey=0.5, exposure=2.0)
    files = render_files(scene, ctx)
    (tmp_path / "layers.exr").write_bytes(files["layers.exr"])
    with OpenEXR.File(str(tmp_path / "layers.exr")) as f:
        channels = {name: np.asarray(c.pixels, np.float32) for name, c in f.channels().items()}
    assert set(channels) == {"RGB", "plate", "delta", "O.A"}
    with open_renderer(scene, ctx) as renderer:
        renderer.render_frame()
        images = renderer.images()
    np.testing.assert_array_equal(channels["RGB"], images.composite)
    np.testing.assert_array_equal(channels["plate"], np.float32(2.0) * images.background)
    np.testing.assert_allclose(channels["plate"] + channels["delta"], channels["RGB"], rtol=0, atol=1e-6)
    alpha = channels["O.A"]
    assert alpha.dtype == np.float32 and np.array_equal(alpha, images.coverage)
    partial = (alpha > 0.0) & (alpha < 1.0)
    # a float alpha: more levels than 8 bits would keep only where they differ from 1/255 steps
    assert partial.sum() > 10 and np.all(np.isin(np.round(alpha[partial] * 16), np.arange(1, 16)))
