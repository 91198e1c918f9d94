"""What a part of a method is (:class:`Part`): a piece of its frame that owns GL
objects of its own (the injection, a volume), made by its constructor from what
it works on and freed by ``release()``, with their cost declared beside them
(``cost(scene)``, summed with ``+`` by the method's ``Renderer.cost``;
tests/test_limits.py holds the sum to what is allocated). A method lists its
parts in ``Renderer.parts``, in frame order, and the renderer's default hooks
call their per-frame steps in that order (docs/design.md §5).
"""

from __future__ import annotations

from ..limits import MethodCost


class Part:
    """A step it does not have does nothing."""

    @staticmethod
    def cost(scene) -> MethodCost:
        """What its GL objects and its passes add to the frame (limits.py asks before any exists)."""
        return MethodCost()

    def begin_frame(self, stage) -> None:
        """Before the lights of a frame that draws them."""

    def light_side(self, stage, maps) -> None:
        """One light's work that does not depend on the camera, with its maps
        (:class:`~deltafield.methods.light_maps.LightMaps`) drawn."""

    def end_light_side(self, stage) -> None:
        """After every light, what does not depend on the camera."""

    def readable(self) -> dict:
        """{name: () -> array} of the intermediate images it offers (``Renderer.read``)."""
        return {}

    def release(self) -> None:
        """Free its GL objects."""
