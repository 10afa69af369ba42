"""A minimal glTF 2.0 binary (GLB) builder: one buffer (the BIN chunk), buffer views,
accessors, and the JSON document around them (glTF 2.0 spec, section 4.4 "GLB File Format")."""

from __future__ import annotations

import json
import struct

import numpy as np

GLB_MAGIC, GLB_VERSION = 0x46546C67, 2           # "glTF", version 2
CHUNK_JSON, CHUNK_BIN = 0x4E4F534A, 0x004E4942   # "JSON", "BIN\0"
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
FLOAT, UNSIGNED_INT = 5126, 5125
ACCESSOR_TYPES = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4"}
COMPONENT_TYPES = {np.dtype(np.float32): FLOAT, np.dtype(np.uint32): UNSIGNED_INT}


class GlbBuilder:
    """Collects binary data and the JSON document of one GLB file.

    `document` is the glTF JSON (a dict); every add_* call appends to it and returns the
    index of what it added. Buffer views start on 8-byte boundaries (glTF requires 4 for
    accessors; 8 keeps float64 readers happy too)."""

    def __init__(self, generator: str):
        self.document: dict = {"asset": {"version": "2.0", "generator": generator}}
        self._chunks: list[bytes] = []
        self._length = 0

    def _append(self, key: str, item: dict) -> int:
        items = self.document.setdefault(key, [])
        items.append(item)
        return len(items) - 1

    def add_buffer_view(self, data: bytes, target: int | None = None) -> int:
        """A buffer view over `data` (bytes), optionally with a GPU buffer target."""
        pad = (-self._length) % 8
        self._chunks.append(b"\0" * pad)
        self._length += pad
        view = {"buffer": 0, "byteOffset": self._length, "byteLength": len(data)}
        if target is not None:
            view["target"] = target
        self._chunks.append(bytes(data))
        self._length += len(data)
        return self._append("bufferViews", view)

    def add_accessor(self, array: np.ndarray, target: int, *, bounds: bool = False) -> int:
        """An accessor over `array` (float32 (count, 1..4) or uint32 (count,)), in its own view;
        bounds=True records min and max per component (POSITION requires them)."""
        array = np.ascontiguousarray(array)
        components = 1 if array.ndim == 1 else array.shape[1]
        accessor = {"bufferView": self.add_buffer_view(array.astype(array.dtype.newbyteorder("<")).tobytes(), target),
                    "componentType": COMPONENT_TYPES[array.dtype], "count": int(array.shape[0]),
                    "type": ACCESSOR_TYPES[components]}
        if bounds:
            accessor["min"] = np.asarray(array.min(axis=0), np.float64).reshape(-1).tolist()
            accessor["max"] = np.asarray(array.max(axis=0), np.float64).reshape(-1).tolist()
        return self._append("accessors", accessor)

    def add(self, key: str, item: dict) -> int:
        """Append `item` to the document's list `key` (materials, images, ...): its index."""
        return self._append(key, item)

    def use_extension(self, name: str) -> None:
        """List `name` in extensionsUsed (once)."""
        used = self.document.setdefault("extensionsUsed", [])
        if name not in used:
            used.append(name)

    def glb(self) -> bytes:
        """The whole GLB file: header, JSON chunk (space padded), BIN chunk (zero padded)."""
        binary = b"".join(self._chunks)
        binary += b"\0" * ((-len(binary)) % 4)
        document = dict(self.document)
        if binary:
            document["buffers"] = [{"byteLength": len(binary)}]
        text = json.dumps(document, separators=(",", ":")).encode()
        text += b" " * ((-len(text)) % 4)
        chunks = struct.pack("<II", len(text), CHUNK_JSON) + text
        if binary:
            chunks += struct.pack("<II", len(binary), CHUNK_BIN) + binary
        return struct.pack("<III", GLB_MAGIC, GLB_VERSION, 12 + len(chunks)) + chunks


def read_glb(data: bytes) -> tuple[dict, bytes]:
    """(JSON document, BIN chunk bytes) of a GLB file's bytes; ValueError when malformed."""
    magic, version, length = struct.unpack_from("<III", data, 0)
    if magic != GLB_MAGIC or version != GLB_VERSION or length != len(data):
        raise ValueError("not a glTF 2.0 binary")
    json_length, kind = struct.unpack_from("<II", data, 12)
    if kind != CHUNK_JSON:
        raise ValueError("the first GLB chunk is not JSON")
    document = json.loads(data[20:20 + json_length])
    offset = 20 + json_length
    binary = b""
    if offset < len(data):
        bin_length, kind = struct.unpack_from("<II", data, offset)
        binary = data[offset + 8:offset + 8 + bin_length]
    return document, binary


def buffer_view_bytes(document: dict, binary: bytes, index: int) -> bytes:
    """The bytes of buffer view `index` of a GLB read by read_glb."""
    view = document["bufferViews"][index]
    start = view.get("byteOffset", 0)
    return binary[start:start + view["byteLength"]]
