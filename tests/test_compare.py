"""``deltafield compare``: the metrics on arrays with known answers, and bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from deltafield.errors import InputError
from deltafield.evaluation.metrics import Result, compare, compare_folders, flicker, psnr_db, relative_delta_error
from deltafield.imageio import encode_exr, encode_png, srgb_to_linear
from helpers import run_command


def _result(background, delta, mask):
    return Result(np.asarray(background + delta, np.float32), np.asarray(delta, np.float32), mask)


def _scene():
    """4 x 4 image, background 1.0; the reference darkens row 0 by 0.5, brightens
    row 1 by 0.2, adds 0.01 (under 5%) in row 2; pixel (3, 3) is O."""
    h = w = 4
    bg = np.ones((h, w, 3), np.float32)
    ref = np.zeros((h, w, 3), np.float32)
    ref[0] = -0.5
    ref[1] = 0.2
    ref[2] = 0.01
    mask = np.zeros((h, w), bool)
    mask[3, 3] = True
    return bg, ref, mask


def test_metrics_on_known_arrays():
    bg, ref, mask = _scene()
    cand = np.zeros_like(ref)
    cand[0, :2] = -0.5  # half the shadow, exactly
    cand[1, :1] = 0.1   # a quarter of the bleeding, at half strength (still > 5%)
    cand[1, 1:2] = 0.02  # too weak to count as brightening
    cand[3, 3] = 7.0    # O's pixel: not a real pixel
    reference, candidate = _result(bg, ref, mask), _result(bg, cand, mask)
    scores = compare(reference, candidate)
    real = ~mask
    # sum |c - r| over real pixels and channels / sum |r|.
    num = 3 * (2 * 0.5 + 0.1 + 0.18 + 2 * 0.2 + 4 * 0.01)
    den = 3 * (4 * 0.5 + 4 * 0.2 + 4 * 0.01)
    assert scores["relative_delta_error"] == pytest.approx(num / den, rel=1e-6)
    assert relative_delta_error(ref, ref, real) == 0.0
    assert relative_delta_error(ref, np.zeros_like(ref), real) == pytest.approx(1.0)
    assert scores["shadow_agreement"] == pytest.approx(0.5)
    assert scores["bleeding_agreement"] == pytest.approx(0.25)
    assert scores["pixels"] == {"real": 15, "object": 1, "reference_shadow": 4, "reference_bleeding": 4}
    assert scores["delta_sum_real"]["reference"] == pytest.approx(3 * (-2.0 + 0.8 + 0.04), rel=1e-6)
    assert scores["mask_iou"] == 1.0


def test_agreement_is_none_without_reference_pixels():
    bg, ref, mask = _scene()
    ref[:] = 0.0
    scores = compare(_result(bg, ref, mask), _result(bg, ref, mask))
    assert scores["shadow_agreement"] is None and scores["bleeding_agreement"] is None
    assert scores["relative_delta_error"] == 0.0
    assert scores["psnr_all_db"] == math.inf


def test_psnr_known_value():
    # sRGB 0.5 against sRGB 0.6 everywhere: MSE 0.01, 20 dB.
    a = np.full((2, 3, 3), srgb_to_linear(np.float32(0.5)), np.float32)
    b = np.full((2, 3, 3), srgb_to_linear(np.float32(0.6)), np.float32)
    assert psnr_db(a, b) == pytest.approx(20.0, abs=1e-3)
    where = np.zeros((2, 3), bool)
    where[0, 0] = True
    b[1] = a[1]
    assert psnr_db(a, b, where) == pytest.approx(20.0, abs=1e-3)
    assert psnr_db(a, b, np.zeros((2, 3), bool)) is None
    # Values over 1 are displayed as white.
    assert psnr_db(np.full((1, 1, 3), 2.0), np.full((1, 1, 3), 5.0)) == math.inf


def test_psnr_over_objects_only_sees_object_pixels():
    bg, ref, mask = _scene()
    cand = ref.copy()
    cand[0, 0] = -1.0  # a wrong real pixel
    scores = compare(_result(bg, ref, mask), _result(bg, cand, mask))
    assert scores["psnr_object_db"] == math.inf and math.isfinite(scores["psnr_all_db"])


def test_flicker_known_value():
    real = np.ones((1, 2), bool)
    d0 = np.zeros((1, 2, 3))
    d1 = np.full((1, 2, 3), 2.0)
    d2 = np.full((1, 2, 3), 1.0)
    record = flicker([d0, d1, d2], real)
    # changes 2 and 1 -> mean 1.5; mean |delta| = (0 + 2 + 1) / 3 = 1.
    assert record["flicker"] == pytest.approx(1.5)
    assert record["per_step_change"] == [2.0, 1.0]
    with pytest.raises(InputError, match="2 frames"):
        flicker([d0], real)


def test_flicker_against_a_reference_counts_only_the_change_the_reference_lacks():
    real = np.ones((1, 2), bool)
    ref = [np.zeros((1, 2, 3)), np.full((1, 2, 3), -2.0), np.full((1, 2, 3), -4.0)]  # a shadow arriving
    same = flicker(ref, real, ref)
    assert same["flicker"] == 0.0 and same["against_reference"] and same["reference_mean_abs_change"] == 2.0
    # Half the reference's change, plus +-1 of noise on alternate frames.
    cand = [np.zeros((1, 2, 3)), np.full((1, 2, 3), 0.0), np.full((1, 2, 3), -2.0)]
    record = flicker(cand, real, ref)
    # steps: cand 0, -2; ref -2, -2 -> differences 2, 0 -> mean 1; mean |ref| = 2.
    assert record["flicker"] == pytest.approx(0.5)
    assert flicker(cand, real)["against_reference"] is False
    with pytest.raises(InputError, match="reference frames"):
        flicker(cand, real, ref[:2])


def _write(folder, composite, delta, mask, reference=True):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "composite.exr").write_bytes(encode_exr(composite))
    (folder / "delta.exr").write_bytes(encode_exr(delta))
    (folder / "mask.png").write_bytes(encode_png(np.where(mask, 255, 0).astype(np.uint8)))
    if reference:
        (folder / "mu.exr").write_bytes(encode_exr(composite - delta))
        (folder / "rho.exr").write_bytes(encode_exr(composite))


def test_compare_folders_and_command(tmp_path, capsys):
    bg, ref, mask = _scene()
    _write(tmp_path / "ref", bg + ref, ref, mask)
    _write(tmp_path / "cand", bg, np.zeros_like(ref), mask, reference=False)
    scores = compare_folders(tmp_path / "ref", tmp_path / "cand")
    assert scores["relative_delta_error"] == pytest.approx(1.0)
    assert scores["shadow_agreement"] == 0.0
    assert run_command("compare", tmp_path / "ref", tmp_path / "cand", "--out", tmp_path / "s.json") == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["relative_delta_error"] == pytest.approx(1.0)
    assert json.loads((tmp_path / "s.json").read_text()) == printed


def test_compare_bad_input(tmp_path):
    bg, ref, mask = _scene()
    _write(tmp_path / "ref", bg + ref, ref, mask)
    with pytest.raises(InputError, match="candidate folder not found"):
        compare_folders(tmp_path / "ref", tmp_path / "nowhere")
    _write(tmp_path / "cand", bg, ref, mask, reference=False)
    (tmp_path / "cand" / "delta.exr").unlink()
    with pytest.raises(InputError, match="lacks delta.exr"):
        compare_folders(tmp_path / "ref", tmp_path / "cand")
    # A render folder is not a reference: it has no mu.exr / rho.exr.
    _write(tmp_path / "plain", bg + ref, ref, mask, reference=False)
    with pytest.raises(InputError, match="reference folder lacks mu.exr, rho.exr"):
        compare_folders(tmp_path / "plain", tmp_path / "ref")
    big = np.ones((5, 4, 3), np.float32)
    _write(tmp_path / "big", big, big * 0, np.zeros((5, 4), bool), reference=False)
    with pytest.raises(InputError, match="image sizes differ"):
        compare_folders(tmp_path / "ref", tmp_path / "big")
    _write(tmp_path / "badmask", bg, ref, np.zeros((2, 2), bool), reference=False)
    with pytest.raises(InputError, match="mask.png is 2x2"):
        compare_folders(tmp_path / "ref", tmp_path / "badmask")
    _write(tmp_path / "cand2", bg, ref, mask, reference=False)
    (tmp_path / "cand2" / "composite.exr").write_bytes(b"not an exr")
    with pytest.raises(InputError, match="composite.exr"):
        compare_folders(tmp_path / "ref", tmp_path / "cand2")
