"""The dvct method (being split into its spec and its renderer)."""
from .renderer import *  # noqa: F401,F403
