"""The scene's lights at a finite or infinite distance: directional and spot
lights, in SI units (irradiance W/m^2, intensity W/sr, RGB). Their radiometry
(how a light's RSM texel carries flux, the spot's falloff) is docs/design.md
section 3 and docs/radiometry.md; an environment light, which the methods split
into such lights, is :mod:`deltafield.scene.environment`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DirectionalLight:
    direction_world: np.ndarray  # unit vector along which the light travels
    irradiance_w_m2: np.ndarray  # (3,) on a surface perpendicular to the direction
    # Seen from the scene the light is a disc of this angular radius (the sun: 0.27;
    # a window a metre away: several degrees), so its shadows have penumbrae; 0: a point.
    angular_radius_deg: float = 0.0


@dataclass(frozen=True)
class SpotLight:
    """Intensity I f(theta): f = 1 inside ``inner_deg``, linear in angle to 0 at ``outer_deg``."""

    position_world: np.ndarray
    direction_world: np.ndarray  # beam axis, unit, away from the light
    intensity_w_sr: np.ndarray  # (3,) on the axis
    inner_deg: float
    outer_deg: float


Light = DirectionalLight | SpotLight
