"""What trimesh reads of a glTF or GLB file without checking: a buffer's or a GLB
chunk's declared length past the data there, a material's base colour factor or
texture it would replace by a default (:class:`GltfFile`, for :mod:`.mesh_checks`)."""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

from .mesh_assets import image_problem, mesh_resolver, read_asset, unit_number


class GltfFile:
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
                blob, why = read_asset(mesh_resolver(self.path), uri)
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
        blob, why = read_asset(mesh_resolver(self.path), uri)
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
                if not (isinstance(factor, list) and len(factor) in (3, 4) and all(unit_number(x) for x in factor)):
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
            if why is None and (why := image_problem(blob)) is not None:
                why = f"images[{source}]: {why}"
            if why is not None:
                return f"{field}.pbrMetallicRoughness.baseColorTexture: textures[{t}]: {why}"
        return None


def _whole(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool) and x >= 0


def _index(i, items) -> bool:
    """Whether ``i`` is an index into ``items`` (a list, or a dict's int keys)."""
    return _whole(i) and (i in items if isinstance(items, dict) else i < len(items))
