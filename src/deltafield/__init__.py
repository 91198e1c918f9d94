"""deltafield: Delta Radiance Fields for mixed-reality relighting (Franke 2013).

The package registers its methods on import (``deltafield.methods``, which
imports no GL module), so that whatever part of it is imported first, a scene's
settings know every method."""

__version__ = "0.1.0"

from . import methods as _methods  # noqa: E402,F401  (the built-in methods' registration)
