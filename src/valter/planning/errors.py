"""The planning errors a command reports as a runtime problem (exit 1), in a module light
enough for every command's error guard to import (the modules that raise them load
trimesh and scipy)."""


class ModelError(Exception):
    """A model file that cannot be used: missing, unreadable, not a triangle surface (a
    runtime problem, exit 1, unlike a bad option value)."""


class EmptySelectionError(Exception):
    """No face, or no ray-cast sample, lies in the selected region (exit 1)."""
