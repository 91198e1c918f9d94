"""What trimesh reads without checking: a short ASCII PLY or OFF body taken for
the elements it holds, a glTF buffer's and a GLB's declared length ignored, a
material colour or texture it cannot use (NaN, a word, out of [0, 1], a missing
or undecodable image, texture coordinates past the file's) replaced by a
default, all without a word. These checks read the file's own text and headers,
as trimesh does (the same file type by suffix, the same asset resolver), and
leave any other malformation to trimesh's own errors (``reading.read_mesh``).

Here: the two checks and the PLY, OFF and STL bodies; a glTF's and a GLB's are
:mod:`.gltf_checks`, an OBJ's materials :mod:`.obj_checks`, the files a material
names :mod:`.mesh_assets`."""

from __future__ import annotations

import re
import struct
from pathlib import Path

import numpy as np

from ..errors import InputError
from .gltf_checks import GltfFile
from .mesh_assets import mesh_resolver, texture_problem
from .obj_checks import obj_material_problem


def _mesh_error(where: str, mesh_path: Path, what: str) -> InputError:
    return InputError(f"{where}: {mesh_path}: {what}")


def _mesh_bytes(mesh_path: Path, where: str) -> bytes:
    try:
        return mesh_path.read_bytes()
    except OSError as exc:
        raise InputError(f"{where}: cannot read mesh {mesh_path} ({exc.strerror})") from None


def check_mesh_body(mesh_path: Path, where: str) -> None:
    """An InputError where the file holds fewer elements (vertices, faces, bytes) than
    its header declares: an ASCII or binary PLY, an OFF, a binary STL, a glTF whose
    ``buffers[i].byteLength`` (or a buffer view) reaches past the data there, a GLB
    whose header or a chunk declares more bytes than the file has."""
    suffix = mesh_path.suffix.lower()
    if suffix not in (".ply", ".off", ".stl", ".gltf", ".glb"):
        return
    data = _mesh_bytes(mesh_path, where)
    if suffix == ".ply":
        problem = _ply_shortfall(data)
    elif suffix == ".off":
        problem = _off_shortfall(data)
    elif suffix == ".stl":
        problem = _stl_shortfall(data)
    else:
        problem = GltfFile(mesh_path, data).body_problem()
    if problem is not None:
        raise _mesh_error(where, mesh_path, problem)


# PLY's property types (those trimesh reads) as NumPy's.
_PLY_TYPES = {"char": "i1", "uchar": "u1", "short": "i2", "ushort": "u2", "int": "i4", "uint": "u4",
              "int8": "i1", "uint8": "u1", "int16": "i2", "uint16": "u2", "int32": "i4", "uint32": "u4",
              "int64": "i8", "uint64": "u8", "float": "f4", "float16": "f2", "float32": "f4", "float64": "f8",
              "double": "f8"}


def _ply_header(data: bytes):
    """(format, elements, texture file name, offset of the body) of a PLY, elements as
    [(name, count, [(count type or None, type)])]; None where the header is not one
    this reads (trimesh then says what it makes of it)."""
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        return None
    newline = data.find(b"\n", end)
    body = len(data) if newline < 0 else newline + 1
    fmt, elements, texture = None, [], None
    for raw in data[:end].decode("utf-8", "replace").splitlines()[1:]:
        words = raw.split()
        if not words:
            continue
        if words[0] == "format" and len(words) >= 2:
            fmt = words[1]
        elif words[0] == "element":
            if len(words) != 3 or not re.fullmatch(r"\d+", words[2]):
                return None
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property":
            if not elements:
                return None
            if len(words) == 3 and words[1] in _PLY_TYPES:
                elements[-1][2].append((None, _PLY_TYPES[words[1]]))
            elif len(words) == 5 and words[1] == "list" and words[2] in _PLY_TYPES and words[3] in _PLY_TYPES:
                elements[-1][2].append((_PLY_TYPES[words[2]], _PLY_TYPES[words[3]]))
            else:
                return None
        elif "texturefile" in raw.lower():  # "comment TextureFile name.png", as trimesh reads it
            texture = raw[raw.lower().index("texturefile") + 11:].strip()
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        return None
    return fmt, elements, texture, body


def _short(name: str, declared: int, held: int) -> str:
    return (f"truncated: its header declares {_count(declared, f'{name} element', f'{name} elements')} "
            f"('element {name} {declared}'), the file holds {held}")


def _ply_shortfall(data: bytes) -> str | None:
    header = _ply_header(data)
    if header is None:
        return None
    fmt, elements, _, body = header
    if fmt == "ascii":
        # trimesh reads one element a line, in order: a body with fewer (non-blank) lines
        # than the header's counts together lacks that many of the last elements.
        left = sum(1 for line in data[body:].decode("utf-8", "replace").splitlines() if line.strip())
        for name, count, _ in elements:
            if left < count:
                return _short(name, count, left)
            left -= count
        return None
    # Binary: rows of fixed size, a list's length that of the element's first row (as
    # trimesh reads them: it refuses other files as "unexpected length").
    endian = "<" if fmt == "binary_little_endian" else ">"
    pos = body
    for name, count, props in elements:
        if count == 0:
            continue
        row = 0
        for count_type, item_type in props:
            if count_type is None:
                row += np.dtype(item_type).itemsize
                continue
            size = np.dtype(count_type).itemsize
            if pos + row + size > len(data):
                return _short(name, count, 0)
            length = int(np.frombuffer(data, endian + count_type, 1, pos + row)[0])
            if length < 0:
                return None
            row += size + length * np.dtype(item_type).itemsize
        if row and (len(data) - pos) // row < count:
            return _short(name, count, max(0, len(data) - pos) // row)
        pos += row * count
    return None


def _off_shortfall(data: bytes) -> str | None:
    """An OFF's vertex and face lines against its counts (trimesh's reading: comments
    dropped, blank lines skipped, one element a line)."""
    text = re.sub(r"#[^\n]*", "", data.decode("utf-8", "replace"))
    parts = re.split("(COFF|OFF)", text, maxsplit=1)
    if len(parts) != 3:
        return None
    lines = [line for line in parts[2].splitlines() if line.strip()]
    counts = lines[0].split() if lines else []
    if len(counts) < 2 or not all(re.fullmatch(r"\d+", c) for c in counts[:2]):
        return None
    vertices, faces = int(counts[0]), int(counts[1])
    held = len(lines) - 1
    if held < vertices:
        return f"truncated: its header declares {_count(vertices, 'vertex', 'vertices')}, the file holds {held}"
    if held - vertices < faces:
        return f"truncated: its header declares {_count(faces, 'face', 'faces')}, the file holds {held - vertices}"
    return None


def _count(n: int, one: str, many: str) -> str:
    return f"{n} {one if n == 1 else many}"


def _stl_shortfall(data: bytes) -> str | None:
    """A binary STL's triangle count (bytes 80..84) against its size. A file that starts
    with "solid" may be ASCII: left to trimesh."""
    if len(data) < 84 or data.lstrip()[:5].lower() == b"solid":
        return None
    triangles = struct.unpack_from("<I", data, 80)[0]
    if 84 + 50 * triangles > len(data):
        return (f"truncated: its header declares {_count(triangles, 'triangle', 'triangles')} "
                f"({84 + 50 * triangles} bytes), "
                f"the file has {len(data)} bytes")
    return None


def check_mesh_material(mesh_path: Path, where: str) -> None:
    """An InputError where the colour the mesh's material gives (``albedo = "mesh"``)
    is one trimesh would replace without a word: a material colour that is not three
    numbers in [0, 1] (OBJ ``Kd``, glTF ``baseColorFactor``), a texture the material
    names that is not there or not an image (``map_Kd``, ``baseColorTexture``, a PLY's
    ``TextureFile``), a material library or material that is not there, texture
    coordinates a face refers to that the file does not have. A mesh without any
    material is left to trimesh's defaults, as before."""
    suffix = mesh_path.suffix.lower()
    if suffix not in (".obj", ".gltf", ".glb", ".ply"):
        return
    data = _mesh_bytes(mesh_path, where)
    if suffix == ".obj":
        problem = obj_material_problem(mesh_path, data)
    elif suffix == ".ply":
        problem = _ply_texture_problem(mesh_path, data)
    else:
        problem = GltfFile(mesh_path, data).material_problem()
    if problem is not None:
        raise _mesh_error(where, mesh_path, f"albedo = \"mesh\": {problem}")


def _ply_texture_problem(mesh_path: Path, data: bytes) -> str | None:
    header = _ply_header(data)
    if header is None or header[2] is None:
        return None
    why = texture_problem(mesh_resolver(mesh_path), header[2])
    return None if why is None else f"TextureFile {why}"
