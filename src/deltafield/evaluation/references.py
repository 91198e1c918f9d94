"""The path-traced references of the evaluation (docs/evaluation.md), cached.

Per scene three references (Mitsuba 3, :func:`deltafield.reference.render_reference`):

* max_depth 3: the answer the methods are scored against;
* max_depth 2: direct light only, the delta a *perfect* shadows-only renderer gives;
* max_depth 3 with O black (:func:`with_black_object`): separates O's own bounce
  from the light O blocks;

and, for the flicker figure, the path-traced light orbit (:func:`reference_orbit`).
Each is cached in a folder under ``cache_root/<name>_<scene_key>`` and rendered
only when that folder lacks it. :func:`scene_key` hashes what the path tracer
sees of the scene (camera pose and intrinsics, meshes, albedos, lights), not
the render settings: the references do not depend on them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..imageio import decode_image, encode_exr, read_exr, write_files_atomically
from ..reference import REFERENCE_FILES, reference_files, render_reference
from ..sequence import reference_sequence
from .metrics import Result, load_result
from ..scene.model import DirectionalLight

Log = Callable[[str], None]


def _print(text: str) -> None:
    print(text, flush=True)


def scene_key(scene) -> str:
    """12 hex digits of a hash of the camera (K, world_to_camera), every mesh
    (world vertices, faces, albedo) and the lights; settings, the photo and
    the scene's source do not enter it."""
    h = hashlib.sha1()
    for arr in (scene.camera.K, scene.camera.world_to_camera):
        h.update(np.ascontiguousarray(arr, np.float64).tobytes())
    for m in scene.real + scene.synthetic:
        for arr in (m.vertices_world, m.faces, m.albedo_rgb):
            h.update(np.ascontiguousarray(arr).tobytes())
    for light in scene.lights:
        h.update(_light_key(light).encode())
    return h.hexdigest()[:12]


def _light_key(light) -> str:
    """The light's repr; a point-like directional light's as before lights had an
    angular radius, so the caches made then still match."""
    if isinstance(light, DirectionalLight) and light.angular_radius_deg == 0.0:
        return f"DirectionalLight(direction_world={light.direction_world!r}, irradiance_w_m2={light.irradiance_w_m2!r})"
    return repr(light)


def cached_reference(scene, spp: int, max_depth: int, folder: str | Path, background: np.ndarray | None = None,
                     log: Log = _print) -> tuple[Result, np.ndarray]:
    """The reference of ``scene`` at ``spp`` / ``max_depth`` (seed 0) as
    (Result: composite = background + delta, delta, O's mask; path-traced mu).
    Read from ``folder`` when it holds a reference; otherwise rendered and
    written there first (the files of ``deltafield reference``). The composite's
    background is ``background``, or the reference's own mu when None."""
    import cv2

    folder = Path(folder)
    if not all((folder / name).is_file() for name in REFERENCE_FILES):
        start = time.perf_counter()
        r = render_reference(scene, spp=spp, max_depth=max_depth, seed=0)
        write_files_atomically(folder, reference_files(r.mu if background is None else background, r))
        log(f"  reference {folder.name}: {spp} spp, max_depth {max_depth}, {time.perf_counter() - start:.0f} s")
    mask = decode_image(folder / "mask.png", cv2.IMREAD_GRAYSCALE) > 127
    return Result(read_exr(folder / "composite.exr"), read_exr(folder / "delta.exr"), mask), read_exr(folder / "mu.exr")


def with_black_object(scene):
    """The scene with O's albedo 0: O blocks light but reflects none."""
    return dataclasses.replace(scene, synthetic=[dataclasses.replace(m, albedo_rgb=np.zeros(3))
                                                 for m in scene.synthetic])


@dataclass
class EvalScene:
    """A scene ready for the evaluation and its references."""

    name: str
    scene: object  # deltafield.scene.model.Scene; its photo is path-traced
    cache: Path  # the scene's cache folder (cache_root/<name>_<scene_key>)
    ref: Result  # max_depth 3: the answer
    direct: Result  # max_depth 2: direct light only
    black: Result  # max_depth 3, O black

    @property
    def real(self) -> np.ndarray:
        """(H, W) bool: the real pixels (outside the reference's mask of O)."""
        return ~self.ref.mask


def eval_scene(name: str, scene, cache_root: str | Path, ref_spp: int, extra_spp: int,
               reference: Result | None = None, log: Log = _print) -> EvalScene:
    """``scene`` with its references, cached under ``cache_root``.

    Without ``reference`` (the demo) the answer is path traced here at
    ``ref_spp`` and its mu becomes the scene's photo (in place of a render of
    the real scene); with it (the examples, whose photo is already their path
    traced mu) that is the answer. The depth-2 and black-O references are
    path traced at ``extra_spp`` over the scene's photo."""
    cache = Path(cache_root) / f"{name}_{scene_key(scene)}"
    if reference is None:
        reference, mu = cached_reference(scene, ref_spp, 3, cache / f"reference_{ref_spp}", log=log)
        scene.background_rgb = mu
        scene.render_background = False
    bg = scene.background_rgb
    direct, _ = cached_reference(scene, extra_spp, 2, cache / f"direct_{extra_spp}", background=bg, log=log)
    black, _ = cached_reference(with_black_object(scene), extra_spp, 3, cache / f"black_{extra_spp}", background=bg,
                                log=log)
    return EvalScene(name, scene, cache, reference, direct, black)


def load_eval_scene(name: str, cache_root: str | Path, examples_root: str | Path, ref_spp: int, extra_spp: int,
                    log: Log = _print, demo_size: tuple[int, int] = (320, 240)) -> EvalScene:
    """"demo" (the demo scene at ``demo_size``, its answer path traced at
    ``ref_spp``) or an example (``examples_root/<name>``: scene.toml and its
    reference/ folder), with its references (:func:`eval_scene`)."""
    from ..scene.demo import demo_scene
    from ..scene.loader import load_scene

    if name == "demo":
        return eval_scene(name, demo_scene(*demo_size), cache_root, ref_spp, extra_spp, log=log)
    folder = Path(examples_root) / name
    scene = load_scene(folder / "scene.toml")
    reference = load_result(folder / "reference", "reference", ("mu.exr", "rho.exr"))
    return eval_scene(name, scene, cache_root, ref_spp, extra_spp, reference=reference, log=log)


def reference_orbit(scene, folder: str | Path, degrees: float, frames: int, spp: int,
                    log: Log = _print) -> tuple[list[np.ndarray], np.ndarray]:
    """The path-traced light orbit (``deltafield.sequence.reference_sequence``):
    the delta of every frame and O's mask, cached in
    ``folder/orbit_<degrees>deg_<frames>f_<spp>spp``."""
    folder = Path(folder) / f"orbit_{degrees:g}deg_{frames}f_{spp}spp"
    names = [f"delta_{i:03d}.exr" for i in range(frames)]
    if not all((folder / n).is_file() for n in names + ["mask.npy"]):
        start = time.perf_counter()
        deltas, mask = reference_sequence(scene, degrees, frames, spp)
        buffer = io.BytesIO()
        np.save(buffer, mask)
        write_files_atomically(folder, {**{n: encode_exr(d) for n, d in zip(names, deltas)},
                                        "mask.npy": buffer.getvalue()})
        log(f"  reference orbit: {frames} frames, {spp} spp, {time.perf_counter() - start:.0f} s")
    return [read_exr(folder / n) for n in names], np.load(folder / "mask.npy")
