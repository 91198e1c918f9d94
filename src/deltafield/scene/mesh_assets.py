"""The files a mesh's materials name and what they must hold, read as trimesh reads
them: a file found beside the mesh (trimesh's resolver, nothing outside its folder),
an image PIL decodes whole, a colour component in [0, 1]. Shared by the glTF and
OBJ checks (:mod:`.gltf_checks`, :mod:`.obj_checks`) and :mod:`.mesh_checks`."""

from __future__ import annotations

import io
import math
import warnings
from pathlib import Path


def read_asset(resolver, name: str) -> tuple[bytes | None, str | None]:
    """(bytes, None) of a file a mesh names, found as trimesh finds it, or (None, why not)."""
    try:
        return resolver.get(name), None
    except FileNotFoundError:
        return None, f"{name}: not found beside the mesh"
    except ValueError:  # trimesh reads nothing outside the mesh's folder
        return None, f"{name}: outside the mesh's folder (trimesh reads files only from there and below)"
    except OSError as exc:
        return None, f"{name}: cannot be read ({exc.strerror or exc})"


def image_problem(blob: bytes) -> str | None:
    """Why ``blob`` is not an image PIL decodes whole (trimesh's reader), or None."""
    from PIL import Image

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)  # trimesh's own read warns
            with Image.open(io.BytesIO(blob)) as image:
                image.load()
    except Exception as exc:  # PIL raises many kinds for a file it cannot decode
        return f"not a readable image ({exc})"
    return None


def texture_problem(resolver, name: str) -> str | None:
    """Why the texture file ``name`` (as a material names it) is not there or not an image."""
    blob, why = read_asset(resolver, name)
    if why is None:
        why = image_problem(blob)
        return None if why is None else f"{name}: {why}"
    return why


def mesh_resolver(mesh_path: Path):
    from trimesh.resolvers import FilePathResolver

    return FilePathResolver(str(mesh_path))


def unit_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and 0.0 <= x <= 1.0
