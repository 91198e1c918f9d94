"""The photo and the camera's lens (:class:`Photo`), a part every renderer
holds: the photo as the composite's background texture, and the lens model's
remap (photo pixel -> G-buffer position, ``gpu/camera.py``) as an array and as
a texture; with the checks a new camera and its photo pass
(:func:`check_new_camera`, ``Renderer.set_camera``).
"""

from __future__ import annotations

import numpy as np

from ..gpu import camera as cam


class Photo:
    def __init__(self, ctx, camera, background_rgb: np.ndarray):
        size = (camera.width, camera.height)
        self.background = ctx.texture(size, 3, np.ascontiguousarray(background_rgb, dtype=np.float32).tobytes(),
                                      dtype="f4")
        self.background.label = "background"
        self.remap_array = cam.undistort_remap(camera)
        self.remap = ctx.texture(size, 2, self.remap_array.tobytes(), dtype="f4")
        self.remap.label = "remap"

    def set_background(self, background_rgb: np.ndarray) -> None:
        self.background.write(np.ascontiguousarray(background_rgb, dtype=np.float32).tobytes())

    def set_lens(self, old, camera) -> None:
        """The remap of ``camera``, where its intrinsics are not ``old``'s."""
        if not (np.array_equal(old.K, camera.K) and np.array_equal(old.distortion, camera.distortion)):
            self.remap_array = cam.undistort_remap(camera)
            self.remap.write(self.remap_array.tobytes())

    def release(self) -> None:
        self.background.release()
        self.remap.release()


def check_new_camera(old, camera, background_rgb, photo_is_a_render: bool) -> None:
    """A ValueError unless ``camera`` has ``old``'s size and its photo is given
    (with that size) or can be rendered (``photo_is_a_render``)."""
    if (camera.width, camera.height) != (old.width, old.height):
        raise ValueError(f"set_camera: the camera is {camera.width}x{camera.height}, "
                         f"the renderer's targets {old.width}x{old.height}")
    if background_rgb is None and not photo_is_a_render:
        raise ValueError("set_camera: a photo for the new camera is needed (the scene's photo is a file)")
    if background_rgb is not None and np.shape(background_rgb) != (old.height, old.width, 3):
        raise ValueError(f"set_camera: the photo is {np.shape(background_rgb)}, "
                         f"not ({old.height}, {old.width}, 3)")


def register_to_photo(renderer) -> dict | None:
    """The renderer's lights (and albedos) registered to its photo where its
    scene asks (``capture/registration.py``): the registration's report, or None."""
    s, scene = renderer.scene.settings, renderer.scene
    if s.light_registration == "off" and not scene.albedo_from_photo:
        return None
    from .registration import register_renderer

    return register_renderer(renderer, s.light_registration, scene.albedo_from_photo)
