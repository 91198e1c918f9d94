"""The demo command end to end: every file, and images that show something."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from deltafield.methods import get_method, method_names
from deltafield.scene.settings import common_declarations
from helpers import OUTPUT_FILES


def test_demo_writes_every_file_with_content(cli, tmp_path):
    out = tmp_path / "demo"
    assert cli("demo", "--out", out, "--rsm-resolution", "128", "--lpv-resolution", "16",
               "--method", "dlpv", "--propagation-steps", "16").rc == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUT_FILES)
    timings = json.loads((out / "timings.json").read_text())
    assert set(timings["stages_ms"]) == {"rsm", "inject", "propagate", "gbuffer", "composite"}
    assert timings["renderer"] and timings["settings"]["lpv_resolution"] == 16
    composite = cv2.imread(str(out / "composite.png"))
    no_light = cv2.imread(str(out / "no_illumination.png"))
    coverage = cv2.imread(str(out / "mask.png"), cv2.IMREAD_GRAYSCALE)
    mask, whole = coverage > 0, coverage == 255
    assert 0.01 < mask.mean() < 0.3 and ((coverage > 0) & (coverage < 255)).any()  # antialiased edges
    assert composite.std() > 20  # not a flat or black image
    # The DLPV changes the real scene (shadow + bounce) but not the pixels O covers whole.
    diff = np.abs(composite.astype(int) - no_light.astype(int)).sum(axis=2)
    assert diff[~mask].max() > 30
    assert diff[whole].max() == 0


def test_the_default_method_is_delta_cone_tracing(cli, tmp_path):
    out = tmp_path / "default"
    assert cli("demo", "--out", out, "--rsm-resolution", "64", "--lpv-resolution", "8").rc == 0
    assert json.loads((out / "timings.json").read_text())["settings"]["method"] == "dvct"


SMALL_SETTINGS = {"propagation_steps": "4", "dir_vpls": "16"}


@pytest.mark.parametrize("method", [m for m in method_names() if m != "dlpv"])
def test_every_method_writes_the_same_files(cli, tmp_path, method):
    out = tmp_path / method
    own = [arg for name, value in SMALL_SETTINGS.items() if name in get_method(method).setting_names
           for arg in ("--" + name.replace("_", "-"), value)]
    assert cli("demo", "--out", out, "--rsm-resolution", "64", "--lpv-resolution", "8",
               "--method", method, *own).rc == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUT_FILES)
    timings = json.loads((out / "timings.json").read_text())
    assert timings["settings"]["method"] == method
    # the settings the method read, and no other method's
    assert set(timings["settings"]) == {d.flat for d in common_declarations()} | set(get_method(method).setting_names)
    assert timings["settings"].get("dir_vpls") == (16 if method == "dir" else None)
    composite = cv2.imread(str(out / "composite.png")).astype(int)
    no_light = cv2.imread(str(out / "no_illumination.png")).astype(int)
    coverage = cv2.imread(str(out / "mask.png"), cv2.IMREAD_GRAYSCALE)
    # Every method darkens some real pixels (O's shadow) and leaves the pixels O covers whole alone.
    darker = (composite - no_light).sum(axis=2)
    assert darker[coverage == 0].min() < -30
    assert darker[coverage == 255].max() == 0
