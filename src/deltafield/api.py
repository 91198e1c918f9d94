"""Library entry points behind the commands: configure a scene, render it to
the files of the command-line contract, benchmark it."""

from __future__ import annotations


import numpy as np

from .errors import InputError
from .evaluation.timing import time_frames
from .methods import open_renderer
from .scene.settings import methods_using, unused_settings
from .outputs import frame_files, timings_record
from .scene.model import Scene
from .scene.settings_schema import settings_model


def apply_overrides(scene: Scene, overrides: dict) -> Scene:
    """Setting overrides (None: not given), validated by the same schema as the
    file; a setting the (resulting) method does not read is an error."""
    overrides = {k: v for k, v in overrides.items() if v is not None}
    if not overrides:
        return scene
    merged = scene.settings.flat() | overrides
    try:
        spec = settings_model().model_validate(merged)
    except Exception as exc:
        err = exc.errors()[0]  # type: ignore[attr-defined]
        field = ".".join(str(p) for p in err["loc"])
        message = err["msg"].removeprefix("Value error, ")
        raise InputError(f"--{field.replace('_', '-')}: {message}" if field else message) from None
    for name in unused_settings(spec.method, overrides):
        users = methods_using(name)
        raise InputError(f"--{name.replace('_', '-')}: only the {', '.join(users)} method{'s' * (len(users) > 1)} "
                         f"read{'s' * (len(users) == 1)} it, not {spec.method}")
    try:
        return scene.with_settings(**overrides)
    except ValueError as exc:  # a rule between the method's settings
        raise InputError(str(exc)) from None


def render_files(scene: Scene, ctx=None) -> dict[str, bytes]:
    """One frame of the scene's method, as the files ``render`` writes."""
    with open_renderer(scene, ctx) as renderer:
        stages = renderer.render_frame()
        images = renderer.images()
        check_finite(images)
        extra = {"static_ms": {"lpv_mu": round(renderer.static_ms, 4)}}
        if renderer.registration is not None:
            extra["registration"] = renderer.registration
        record = timings_record(renderer.gl_renderer, scene.settings, stages, extra)
        return frame_files(renderer.scene, renderer.grid, images, record)


def check_finite(images) -> None:
    """No NaN or Inf reaches a file: a render that holds one is an error (the
    schema's ranges are meant to keep every value float32 can carry)."""
    for name in ("composite", "no_illumination", "delta_only"):
        if not np.all(np.isfinite(getattr(images, name))):
            raise InputError(f"the {name} image holds NaN or Inf: a light, exposure or size beyond what float32 "
                             "carries through the pipeline")


def benchmark(scene: Scene, frames: int = 30, warmup: int = 3) -> dict:
    """Median GPU milliseconds per stage over ``frames`` frames after ``warmup``."""
    if frames < 20:
        raise InputError(f"--frames: at least 20 frames are needed for a median, got {frames}")
    with open_renderer(scene) as renderer:  # its own context, released with it
        timing = time_frames(renderer, frames, warmup)
        record = timings_record(renderer.gl_renderer, scene.settings, timing.median_stages_ms)
        record["total_ms"] = round(timing.median_ms, 4)
        # Frames after which only the camera moved (footage): the light side reused.
        record["camera_only_ms"] = round(time_frames(renderer, frames, 1, camera_only=True).median_ms, 4)
        record["frames"] = frames
        record["resolution"] = [scene.camera.width, scene.camera.height]
        record["static_ms"] = {"lpv_mu": round(renderer.static_ms, 4)}
        return record
