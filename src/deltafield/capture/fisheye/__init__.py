"""Light-probe image geometry: the world direction each pixel sees and its solid angle.

* :mod:`.mapping`: the lens models (four radial fisheye models, cv2.fisheye's
  ``opencv`` model, latitude-longitude) and :class:`ProbeMapping`, which takes
  pixels to world directions and back; :func:`make_mapping` validates the
  probe parameters and builds one;
* :mod:`.solid_angle`: per-pixel solid angle, direction and angular size
  (:func:`pixel_geometry`);
* :mod:`.simulate`: rendering an equirectangular environment through a
  mapping (:func:`simulate_probe`), what that lens would photograph.
"""

from .mapping import (
    FISHEYE_MODELS,
    PROBE_MODELS,
    RADIAL_MODELS,
    UPWARD_CAMERA_TO_WORLD,
    ProbeMapping,
    make_mapping,
    rotation_about_up,
)
from .simulate import sample_latlong, simulate_probe
from .solid_angle import PixelGeometry, default_subdivisions, pixel_geometry

__all__ = [
    "FISHEYE_MODELS",
    "PROBE_MODELS",
    "RADIAL_MODELS",
    "UPWARD_CAMERA_TO_WORLD",
    "PixelGeometry",
    "ProbeMapping",
    "default_subdivisions",
    "make_mapping",
    "pixel_geometry",
    "rotation_about_up",
    "sample_latlong",
    "simulate_probe",
]
