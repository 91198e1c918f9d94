"""Radiometric registration of a renderer's scene to its photo
(``settings.light_registration``, ``albedo = "from_photo"``; docs/desk.md).

The fits themselves, on arrays, are :mod:`deltafield.capture.registration`; here
they are driven by a renderer: the render is its ``render_real_scene()`` (the
real scene alone, lit directly with shadow maps, no indirect light, in the
photo's pixel grid), which real mesh each pixel shows comes from its
``real_surfaces()``, and the result goes back through ``change_real_scene``. The
light scale and the albedos are not both determined by one photo (only their
product is), so :func:`register_renderer` registers the lights on the meshes of
known albedo first, then derives the albedo of the others.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..capture.registration import MODES, albedo_from_photo, fit_light_scale, irradiance_from_render, usable_pixels
from ..errors import InputError
from ..scene.model import DirectionalLight, SpotLight


def scale_lights(lights, rgb_scale) -> list:
    """The lights with their irradiance (directional) or intensity (spot) times ``rgb_scale``."""
    k = np.asarray(rgb_scale, dtype=np.float64).reshape(3)
    out = []
    for light in lights:
        if isinstance(light, DirectionalLight):
            out.append(dataclasses.replace(light, irradiance_w_m2=np.asarray(light.irradiance_w_m2) * k))
        elif isinstance(light, SpotLight):
            out.append(dataclasses.replace(light, intensity_w_sr=np.asarray(light.intensity_w_sr) * k))
        else:  # pragma: no cover - every light kind is one of the two
            raise TypeError(f"cannot scale a {type(light).__name__}")
    return out


def in_volume(renderer, positions) -> np.ndarray:
    """(H, W) bool: world positions inside the renderer's light volume (where the delta lives)."""
    lo = np.asarray(renderer.grid.origin_world, dtype=np.float64)
    hi = np.asarray(renderer.grid.max_world, dtype=np.float64)
    return np.all((positions >= lo) & (positions <= hi), axis=-1)


REGIONS = ("volume", "all")
# Fewer usable pixels than this inside the volume: the fit falls back to the whole view.
MIN_REGION_PIXELS = 500


def register_renderer(renderer, light_registration: str = "off", albedo_from_photo_meshes=(), photo=None,
                      region: str = "volume", **fit_options) -> dict:
    """Register a renderer's lights and/or real albedos to its background photo, in place.

    ``light_registration``: "off" | "scale" | "scale_and_white_balance" (fitted on the
    pixels of real meshes *not* in ``albedo_from_photo_meshes``, whose albedo is known);
    ``albedo_from_photo_meshes``: indices into ``scene.real`` whose albedo is replaced
    by the per-mesh estimate from the photo under the (registered) lights. ``photo``:
    linear (H, W, 3), default ``scene.background_rgb``. ``region``: "volume" fits on
    the real pixels whose surface lies inside the light volume, where the delta is
    applied (falling back to the whole view when fewer than ``MIN_REGION_PIXELS`` are
    usable there); "all" on every real pixel.

    The lights and albedos are changed through the renderer's interface
    (``change_real_scene``), which rebuilds what depends on them once.
    Returns a report (JSON-ready).
    """
    if light_registration not in MODES:
        raise InputError(f"light_registration must be one of {', '.join(MODES)}, got {light_registration!r}")
    from_photo = sorted(set(int(i) for i in albedo_from_photo_meshes))
    scene = renderer.scene
    if any(i < 0 or i >= len(scene.real) for i in from_photo):
        raise ValueError("albedo_from_photo_meshes: index out of range")
    if region not in REGIONS:
        raise ValueError(f"region must be one of {REGIONS}, got {region!r}")
    for i in from_photo:
        if scene.real[i].texture_rgb is not None:
            raise InputError(f"real object '{scene.real[i].name}': albedo = \"from_photo\" is for meshes without "
                             "a texture")
    report: dict = {"light_registration": light_registration}
    if light_registration == "off" and not from_photo:
        return report
    photo = np.asarray(scene.background_rgb if photo is None else photo, dtype=np.float64)
    render = np.asarray(renderer.render_real_scene(), dtype=np.float64)
    ids, positions = renderer.real_surfaces()
    if region == "volume":
        inside = in_volume(renderer, positions)
        if int(usable_pixels(photo, render, (ids > 0) & inside).sum()) >= MIN_REGION_PIXELS:
            ids = np.where(inside, ids, 0)
        else:
            region = "all"
    report["region"] = region
    rgb_scale = np.ones(3)
    if light_registration != "off":
        known = (ids > 0) & ~np.isin(ids, [i + 1 for i in from_photo])
        if not np.any(known):
            raise InputError("light_registration needs a real object of known albedo in view: with every real "
                             "object's albedo = \"from_photo\" only the product light x albedo is determined")
        fit = fit_light_scale(photo, render, known, light_registration, **fit_options)
        rgb_scale = fit.rgb_scale
        report["light"] = fit.as_dict()
    if from_photo:
        albedo_now = np.zeros(photo.shape)
        for i, mesh in enumerate(scene.real):
            albedo_now[ids == i + 1] = np.asarray(mesh.albedo_rgb, dtype=np.float64)
        irradiance = irradiance_from_render(render, albedo_now) * rgb_scale
        wanted = np.isin(ids, [i + 1 for i in from_photo])
        estimate = albedo_from_photo(photo, irradiance, wanted, ids, "mesh", **fit_options)
        report["albedo"] = {}
        albedos = {}
        for i in from_photo:
            name = scene.real[i].name
            if i + 1 not in estimate.per_mesh:
                raise InputError(f"real object '{name}': albedo = \"from_photo\" but none of its pixels is lit "
                                 "and unsaturated in view")
            albedos[i] = estimate.per_mesh[i + 1]
            report["albedo"][name] = {"albedo": [round(float(c), 6) for c in albedos[i]],
                                      "pixels": estimate.pixels[i + 1], "clamped": estimate.clamped[i + 1]}
    else:
        albedos = None
    lights = scale_lights(scene.lights, rgb_scale) if light_registration != "off" else None
    renderer.change_real_scene(lights=lights, albedos=albedos)
    return report
