"""What trimesh reads of an OBJ's materials without checking: its material library
and the materials its faces use (``usemtl``), their ``Kd``, ``Ka``, ``Ks``, ``Ke`` and
``map_Kd`` texture, and the texture coordinates its faces name
(:func:`obj_material_problem`, for :mod:`.mesh_checks`)."""

from __future__ import annotations

import math
from pathlib import Path

from .mesh_assets import mesh_resolver, read_asset, texture_problem, unit_number


def obj_material_problem(mesh_path: Path, data: bytes) -> str | None:
    """The OBJ's material library, the materials its faces use (``usemtl``), their
    ``Kd`` and ``map_Kd``, and the texture coordinates its faces name."""
    text = data.decode("utf-8", "replace").replace("\r\n", "\n").replace("\\\n", "")
    lines = text.splitlines()
    library, used, texcoords = None, {}, 0
    for number, line in enumerate(lines, start=1):
        stripped = line.strip()
        if stripped.startswith("mtllib") and library is None and stripped[6:7].isspace():
            library = stripped[6:].strip()  # trimesh reads the first mtllib line, all of it one name
        elif stripped.startswith("usemtl") and stripped[6:7].isspace():
            used.setdefault(stripped[6:].strip(), number)
        elif stripped.startswith("vt") and stripped[2:3].isspace():
            texcoords += 1
    problem = _vt_problem(lines, texcoords)
    if problem is not None or not used:
        return problem
    if library is None:
        name, number = next(iter(used.items()))
        return f"line {number}: usemtl {name}, but the file names no material library (mtllib)"
    resolver = mesh_resolver(mesh_path)
    blob, why = read_asset(resolver, library)
    if blob is None:
        return f"mtllib {why}"
    return _mtl_problem(blob.decode("utf-8", "replace"), library, used, resolver)


def _vt_problem(lines: list[str], texcoords: int) -> str | None:
    """The first face corner whose texture coordinate (``f v/vt``) is not one of the
    file's ``vt`` lines (1..n, or -n..-1 counted back)."""
    for number, line in enumerate(lines, start=1):
        if "/" not in line or not line.lstrip().startswith("f") or not line.lstrip()[1:2].isspace():
            continue
        for corner in line.split()[1:]:
            parts = corner.split("/")
            if len(parts) < 2 or parts[1] == "":
                continue
            try:
                k = int(parts[1])
            except ValueError:
                return f"line {number}: face corner '{corner}': texture coordinate index is not a whole number"
            if not (1 <= k <= texcoords or -texcoords <= k <= -1):
                have = f"vt 1 to {texcoords}" if texcoords else "no vt lines"
                return f"line {number}: a face refers to texture coordinate (vt) {k}, but the file has {have}"
    return None


def _mtl_problem(text: str, library: str, used: dict, resolver) -> str | None:
    """The ``Kd`` and ``map_Kd`` of each material in ``used`` (names to the OBJ line
    that uses them), in the MTL's text ``text``."""
    materials: dict[str, list] = {}
    current = None
    for number, line in enumerate(text.splitlines(), start=1):
        words = line.strip().split()
        if len(words) < 1:
            continue
        key = words[0].lower()
        if key == "newmtl":
            current = materials.setdefault(" ".join(words[1:]), [])
        elif current is not None and key in ("kd", "map_kd", "ka", "ks", "ke"):
            current.append((number, key, line))
    for name, obj_line in used.items():
        if name not in materials:
            return f"usemtl {name} (line {obj_line}): {library} has no material of that name"
        for number, key, line in materials[name]:
            where = f"{library}:{number}: material '{name}'"
            if key == "kd":
                values = line.split()[1:]
                if len(values) != 3 or not all(unit_number(_float(v)) for v in values):
                    return f"{where}: Kd must be 3 numbers in [0, 1] (r g b), got '{' '.join(values)}'"
            elif key in ("ka", "ks", "ke"):
                # trimesh drops every material of the file at any other count (the form "Ks 0.5" too)
                values = line.split()[1:]
                if len(values) != 3:
                    return (f"{where}: {line.split()[0]} must be 3 numbers (r g b) for the material to be read, "
                            f"got '{' '.join(values)}'")
            else:
                texture = line[line.lower().index("map_kd") + 6:].strip()  # all of the rest, as trimesh reads it
                if not texture:
                    return f"{where}: map_Kd names no file"
                if texture.startswith("-"):
                    return (f"{where}: map_Kd {texture}: trimesh reads no options (-s, -o, ...) here, "
                            "only the file's name")
                why = texture_problem(resolver, texture)
                if why is not None:
                    return f"{where}: map_Kd {why}"
    return None


def _float(word: str) -> float:
    try:
        return float(word)
    except ValueError:
        return math.nan
