"""Golden images: the panels and the composite of the built-in demo and of
examples/tabletop/scene.toml (the DLPV), and of the demo by the default method
(dvct), and a small composite of the demo by every registered method and
variant (``methods/<method>[-<variant>]``), rendered on llvmpipe through
``deltafield.api.render_files``, against PNGs under ``tests/golden/<scene>/``.

Tolerance, per image (8-bit sRGB, per channel):

* a difference of 1 is allowed anywhere: a float that moved by a rounding step
  (another Mesa or LLVM version, FMA contraction) lands in the next 8-bit value;
* a difference of 2 to 8 is allowed on at most 0.1 % of the pixels (19 of the
  160x120): single pixels on a steep gradient, an edge or a shadow-map texel;
* a difference above 8 is allowed nowhere: that is a visible change (an edge, a
  shadow or a volume dot that moved, a tint), which is what this test is for.

llvmpipe renders are bit-exact run to run today, so the room is for other Mesa
versions only; on another GL renderer (a GPU) the test skips. On a failure the
rendered image and the difference (times 16) are written to
``tests/golden/_failed/<scene>/`` (ignored by git) and the message says where.

Regenerate after an intended change (and look at the images before committing):
``DELTAFIELD_REGENERATE_GOLDEN=1 python -m pytest tests/test_golden.py``
(docs/testing.md).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from deltafield.api import render_files
from deltafield.methods import all_methods
from helpers import EXAMPLES, demo, scaled_camera

GOLDEN = Path(__file__).resolve().parent / "golden"
FAILED = GOLDEN / "_failed"
REGENERATE = os.environ.get("DELTAFIELD_REGENERATE_GOLDEN", "") not in ("", "0")

IMAGES = ("no_illumination.png", "relit.png", "delta_only.png", "volume.png", "composite.png")
SETTINGS = {"method": "dlpv", "rsm_resolution": 128, "lpv_resolution": 16, "propagation_steps": 8}
WIDTH, HEIGHT = 160, 120

ANY_PIXEL = 1  # allowed anywhere
FEW_PIXELS = 8  # allowed on at most FEW_SHARE of the pixels; nothing above
FEW_SHARE = 0.001
AMPLIFY = 16  # of the difference image


def _demo():
    return demo(WIDTH, HEIGHT, SETTINGS)


def _tabletop():
    from deltafield.scene.loader import load_scene

    scene = load_scene(EXAMPLES / "tabletop" / "scene.toml").with_settings(**SETTINGS)
    # The photo is a render of the real scene: only its size has to follow the camera's.
    return dataclasses.replace(scene, camera=scaled_camera(scene.camera, WIDTH, HEIGHT),
                               background_rgb=np.zeros((HEIGHT, WIDTH, 3), np.float32))


def _demo_dvct():
    """The default method (dvct) on the demo, at the settings the goldens share."""
    return demo(WIDTH, HEIGHT, {"method": "dvct", "rsm_resolution": 128, "lpv_resolution": 16})


# One small composite for every registered method and each variant its spec declares (a new method gets its
# golden from the registry: the test fails, naming the file to write, until it has one).
METHOD_SIZE = (64, 48)
METHOD_SETTINGS = {"rsm_resolution": 64, "lpv_resolution": 8, "propagation_steps": 4, "dir_vpls": 32}


def method_cases() -> dict[str, dict]:
    """{golden folder: the flat settings of a method and variant} (``methods/dvct-extinction``)."""
    return {f"methods/{spec.name}" + (f"-{variant}" if variant else ""): {"method": spec.name} | dict(changes)
            for spec in all_methods() for variant, changes in {"": {}, **spec.variants}.items()}


def _method_scene(settings: dict):
    return lambda: demo(*METHOD_SIZE, METHOD_SETTINGS, **settings)


SCENES = {"demo": _demo, "tabletop": _tabletop, "demo_dvct": _demo_dvct} | {
    case: _method_scene(settings) for case, settings in method_cases().items()}
CASES = [pytest.param(scene, name, id=f"{scene}-{name.removesuffix('.png')}") for scene in SCENES
         for name in (("composite.png",) if scene.startswith("methods/") else IMAGES)]


@pytest.fixture(scope="module")
def renders() -> dict:
    """{scene: render_files(...)}, each scene rendered once for the module."""
    return {}


def _decode(png: bytes) -> np.ndarray:
    return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)


def _mismatch(got: np.ndarray, want: np.ndarray) -> str | None:
    """What is wrong with ``got`` against ``want`` beyond the tolerance, or None."""
    if got.shape != want.shape:
        return f"size {got.shape} instead of the golden's {want.shape}"
    diff = np.abs(got.astype(np.int16) - want.astype(np.int16))
    per_pixel = diff.max(axis=2) if diff.ndim == 3 else diff
    worst = int(per_pixel.max())
    few = int(np.count_nonzero(per_pixel > ANY_PIXEL))
    allowed = int(FEW_SHARE * per_pixel.size)
    if worst > FEW_PIXELS or few > allowed:
        return (f"{few} pixels ({few / per_pixel.size:.3%}) differ by more than {ANY_PIXEL} (allowed: {allowed}, "
                f"up to {FEW_PIXELS}); the largest difference is {worst} of 255")
    return None


@pytest.mark.parametrize("scene, name", CASES)
def test_matches_the_golden_image(ctx, renders, scene, name):
    if "llvmpipe" not in ctx.info["GL_RENDERER"]:
        pytest.skip(f"the golden images are llvmpipe renders; this context is {ctx.info['GL_RENDERER']}")
    if scene not in renders:
        renders[scene] = render_files(SCENES[scene](), ctx)
    png = renders[scene][name]
    golden = GOLDEN / scene / name
    if REGENERATE:
        golden.parent.mkdir(parents=True, exist_ok=True)
        golden.write_bytes(png)
        pytest.skip(f"regenerated {golden}")
    assert golden.is_file(), (f"{golden} is missing: DELTAFIELD_REGENERATE_GOLDEN=1 python -m pytest "
                              "tests/test_golden.py writes it")
    got, want = _decode(png), _decode(golden.read_bytes())
    rendered_path = FAILED / scene / name
    diff_path = FAILED / scene / f"{name.removesuffix('.png')}.diff.png"
    problem = _mismatch(got, want)
    if problem is None:
        rendered_path.unlink(missing_ok=True)  # a failure from an earlier run
        diff_path.unlink(missing_ok=True)
        return
    rendered_path.parent.mkdir(parents=True, exist_ok=True)
    rendered_path.write_bytes(png)
    written = f"rendered: {rendered_path}"
    if got.shape == want.shape:
        diff = np.abs(got.astype(np.int16) - want.astype(np.int16)) * AMPLIFY
        cv2.imwrite(str(diff_path), np.clip(diff, 0, 255).astype(np.uint8))
        written += f", difference x{AMPLIFY}: {diff_path}"
    pytest.fail(f"{scene}/{name}: {problem}. Golden: {golden}; {written}. If the change is intended, "
                "DELTAFIELD_REGENERATE_GOLDEN=1 python -m pytest tests/test_golden.py rewrites the goldens.")
