"""What trimesh reads without checking: a short ASCII PLY or OFF body taken for
the elements it holds, a glTF buffer's and a GLB's declared length ignored, a
material colour or texture it cannot use (NaN, a word, out of [0, 1], a missing
or undecodable image, texture coordinates past the file's) replaced by a
default, all without a word. These checks read the file's own text and headers,
as trimesh does (the same file type by suffix, the same asset resolver), and
leave any other malformation to trimesh's own errors (``reading.read_mesh``)."""

from __future__ import annotations

import base64
import io
import json
import math
import re
import struct
import warnings
from pathlib import Path

import numpy as np

from ..errors import InputError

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
        problem = _Gltf(mesh_path, data).body_problem()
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


def _asset(resolver, name: str) -> tuple[bytes | None, str | None]:
    """(bytes, None) of a file a mesh names, found as trimesh finds it, or (None, why not)."""
    try:
        return resolver.get(name), None
    except FileNotFoundError:
        return None, f"{name}: not found beside the mesh"
    except ValueError:  # trimesh reads nothing outside the mesh's folder
        return None, f"{name}: outside the mesh's folder (trimesh reads files only from there and below)"
    except OSError as exc:
        return None, f"{name}: cannot be read ({exc.strerror or exc})"


def _image_problem(blob: bytes) -> str | None:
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


def _texture_problem(resolver, name: str) -> str | None:
    """Why the texture file ``name`` (as a material names it) is not there or not an image."""
    blob, why = _asset(resolver, name)
    if why is None:
        why = _image_problem(blob)
        return None if why is None else f"{name}: {why}"
    return why


def _resolver(mesh_path: Path):
    from trimesh.resolvers import FilePathResolver

    return FilePathResolver(str(mesh_path))


class _Gltf:
    """A glTF or GLB file's JSON and binary data, as trimesh reads them."""

    JSON, BIN = 0x4E4F534A, 0x004E4942

    def __init__(self, path: Path, data: bytes):
        self.path, self.data = path, data
        self.glb = path.suffix.lower() == ".glb"
        self.doc, self.bin, self.problem = None, None, None
        self._buffers: dict[int, bytes | None] = {}
        text = data
        if self.glb:
            if len(data) < 12 or data[:4] != b"glTF":
                return
            length = struct.unpack_from("<I", data, 8)[0]
            if length > len(data):
                self.problem = f"truncated: its GLB header declares {length} bytes, the file has {len(data)}"
                return
            text, pos = None, 12
            while pos + 8 <= length:
                size, kind = struct.unpack_from("<II", data, pos)
                pos += 8
                if pos + size > length:
                    self.problem = (f"truncated: a GLB chunk declares {size} bytes at byte {pos}, the file has "
                                    f"{length - pos} more")
                    return
                if kind == self.JSON and text is None:
                    text = data[pos:pos + size]
                elif kind == self.BIN and self.bin is None:
                    self.bin = data[pos:pos + size]
                pos += size
            if text is None:
                return
        try:
            doc = json.loads(text.decode("utf-8"))
        except (UnicodeDecodeError, ValueError, RecursionError):
            return  # trimesh's error says so
        self.doc = doc if isinstance(doc, dict) else None

    def _list(self, key: str) -> list:
        value = self.doc.get(key) if self.doc is not None else None
        return value if isinstance(value, list) else []

    def buffer(self, index: int) -> tuple[bytes | None, str | None]:
        """(data, None) of ``buffers[index]``, or (None, why not) (None, None: unknown)."""
        buffers = self._list("buffers")
        if not _index(index, buffers) or not isinstance(buffers[index], dict):
            return None, None
        uri = buffers[index].get("uri")
        if uri is None:
            return (self.bin, None) if self.glb and index == 0 and self.bin is not None else (None, None)
        if not isinstance(uri, str):
            return None, None
        if index not in self._buffers:
            start = uri.find("base64,")
            if start >= 0:
                try:
                    self._buffers[index] = base64.b64decode(uri[start + 7:])
                except ValueError:
                    return None, f"buffers[{index}].uri: not valid base64 data"
            else:
                blob, why = _asset(_resolver(self.path), uri)
                if blob is None:
                    return None, f"buffers[{index}].uri: {why}"
                self._buffers[index] = blob
        return self._buffers[index], None

    def body_problem(self) -> str | None:
        if self.problem is not None or self.doc is None:
            return self.problem
        held: dict[int, int] = {}
        for i, buffer in enumerate(self._list("buffers")):
            declared = buffer.get("byteLength") if isinstance(buffer, dict) else None
            if not _whole(declared):
                continue
            data, why = self.buffer(i)
            if why is not None:
                return why
            if data is None:
                continue
            held[i] = len(data)
            if declared > len(data):
                return f"truncated: buffers[{i}].byteLength is {declared}, but its data holds {len(data)} bytes"
        for j, view in enumerate(self._list("bufferViews")):
            if not isinstance(view, dict) or not _index(view.get("buffer"), held):
                continue
            offset, length = view.get("byteOffset", 0), view.get("byteLength")
            if all(_whole(x) for x in (offset, length)) and offset + length > held[view["buffer"]]:
                return (f"bufferViews[{j}] reaches byte {offset + length}, but buffers[{view['buffer']}] holds "
                        f"{held[view['buffer']]} bytes")
        return None

    def image(self, index: int) -> tuple[bytes | None, str | None]:
        """(bytes, None) of ``images[index]``, or (None, why not)."""
        images = self._list("images")
        if not _index(index, images) or not isinstance(images[index], dict):
            return None, f"images[{index}]: no such image"
        image = images[index]
        where = f"images[{index}]"
        if image.get("mimeType") == "image/ktx2":
            return None, f"{where}: a KTX2 image, which trimesh does not read"
        if "bufferView" in image:
            views = self._list("bufferViews")
            k = image["bufferView"]
            view = views[k] if _index(k, views) else None
            if not isinstance(view, dict):
                return None, f"{where}.bufferView: no such buffer view"
            data, why = self.buffer(view.get("buffer"))
            offset, length = view.get("byteOffset", 0), view.get("byteLength")
            if data is None or not (_whole(offset) and _whole(length)):
                return None, why or f"{where}: its buffer view's data is not there"
            return data[offset:offset + length], None
        uri = image.get("uri")
        if not isinstance(uri, str):
            return None, f"{where}: neither a uri nor a bufferView"
        start = uri.find("base64,")
        if start >= 0:
            try:
                return base64.b64decode(uri[start + 7:]), None
            except ValueError:
                return None, f"{where}.uri: not valid base64 data"
        blob, why = _asset(_resolver(self.path), uri)
        return blob, None if why is None else f"{where}.uri: {why}"

    def material_problem(self) -> str | None:
        """What is wrong with the base colour of a material a primitive uses: its
        ``baseColorFactor`` (numbers in [0, 1]) or its ``baseColorTexture`` (an image there
        and decodable)."""
        if self.doc is None:
            return None
        materials, used = self._list("materials"), []
        for m, mesh in enumerate(self._list("meshes")):
            primitives = mesh.get("primitives") if isinstance(mesh, dict) else None
            for p, primitive in enumerate(primitives if isinstance(primitives, list) else []):
                if isinstance(primitive, dict) and "material" in primitive:
                    index = primitive["material"]
                    if not _index(index, materials) or not isinstance(materials[index], dict):
                        return f"meshes[{m}].primitives[{p}].material: no material {json.dumps(index)}"
                    if index not in used:
                        used.append(index)
        for index in used:
            field = f"materials[{index}]"
            pbr = materials[index].get("pbrMetallicRoughness") or {}
            if not isinstance(pbr, dict):
                return f"{field}.pbrMetallicRoughness: not an object"
            if "baseColorFactor" in pbr:
                factor = pbr["baseColorFactor"]
                if not (isinstance(factor, list) and len(factor) in (3, 4) and all(_unit_number(x) for x in factor)):
                    return (f"{field}.pbrMetallicRoughness.baseColorFactor: must be 4 numbers in [0, 1], got "
                            f"{json.dumps(factor)}")
            texture = pbr.get("baseColorTexture")
            if texture is None:
                continue
            textures = self._list("textures")
            t = texture.get("index") if isinstance(texture, dict) else None
            if not _index(t, textures) or not isinstance(textures[t], dict):
                return f"{field}.pbrMetallicRoughness.baseColorTexture: no texture {t}"
            if "source" not in textures[t]:
                continue  # an extension's image (trimesh's to read)
            source = textures[t]["source"]
            blob, why = self.image(source)
            if why is None and (why := _image_problem(blob)) is not None:
                why = f"images[{source}]: {why}"
            if why is not None:
                return f"{field}.pbrMetallicRoughness.baseColorTexture: textures[{t}]: {why}"
        return None


def _whole(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool) and x >= 0


def _index(i, items) -> bool:
    """Whether ``i`` is an index into ``items`` (a list, or a dict's int keys)."""
    return _whole(i) and (i in items if isinstance(items, dict) else i < len(items))


def _unit_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and 0.0 <= x <= 1.0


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
        problem = _obj_material_problem(mesh_path, data)
    elif suffix == ".ply":
        problem = _ply_texture_problem(mesh_path, data)
    else:
        problem = _Gltf(mesh_path, data).material_problem()
    if problem is not None:
        raise _mesh_error(where, mesh_path, f"albedo = \"mesh\": {problem}")


def _ply_texture_problem(mesh_path: Path, data: bytes) -> str | None:
    header = _ply_header(data)
    if header is None or header[2] is None:
        return None
    why = _texture_problem(_resolver(mesh_path), header[2])
    return None if why is None else f"TextureFile {why}"


def _obj_material_problem(mesh_path: Path, data: bytes) -> str | None:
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
    resolver = _resolver(mesh_path)
    blob, why = _asset(resolver, library)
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
                if len(values) != 3 or not all(_unit_number(_float(v)) for v in values):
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
                why = _texture_problem(resolver, texture)
                if why is not None:
                    return f"{where}: map_Kd {why}"
    return None


def _float(word: str) -> float:
    try:
        return float(word)
    except ValueError:
        return math.nan
