"""How many faces an uploaded mesh file declares, read cheaply from its bytes (no parsing of the geometry).

The catalogue refuses a mesh above ``FRAGCAT_MAX_MESH_FACES`` BEFORE the expensive work (parsing into
arrays, validation and repair, mass properties, the minimum-volume box: ~0.3 ms of one core per
face). The count is the number of face records the file holds, which is what the parser will read:

* binary STL: the 32-bit triangle count after the 80-byte header, when the file's size agrees with
  it (84 + 50 n bytes, as the reader requires); otherwise the file is read as ASCII STL;
* ASCII STL: the number of ``endfacet`` keywords;
* PLY (ASCII or binary): the ``element face N`` line of its text header;
* OBJ: the number of ``f`` lines.

A polygon of PLY or OBJ counts as one face here (the reader splits it into triangles). A file whose
count cannot be read (no PLY header, garbage) gives 0 faces here and is refused by the mesh loader,
which fails fast on such files.
"""

from __future__ import annotations

import re
import struct

__all__ = ["count_faces"]

_PLY_HEADER_MAX = 65_536  # bytes searched for ``end_header``
_PLY_FACES = re.compile(rb"^[ \t]*element[ \t]+face[ \t]+(\d+)[ \t]*\r?$", re.MULTILINE)
_OBJ_FACE = re.compile(rb"^[ \t]*f[ \t]", re.MULTILINE)


def count_faces(data: bytes, ext: str) -> int:
    """The number of faces ``data`` (a mesh file of format ``ext``: stl, ply or obj) declares."""
    ext = ext.lower().lstrip(".")
    if ext == "stl":
        if len(data) >= 84:
            (n,) = struct.unpack_from("<I", data, 80)
            if 84 + 50 * n == len(data):
                return int(n)
        return data.lower().count(b"endfacet")
    if ext == "ply":
        head = data[:_PLY_HEADER_MAX]
        end = head.find(b"end_header")
        match = _PLY_FACES.search(head[: end if end >= 0 else len(head)])
        return int(match.group(1)) if match else 0
    if ext == "obj":
        return sum(1 for _ in _OBJ_FACE.finditer(data))
    raise ValueError(f"unsupported mesh format {ext!r}: expected stl, ply or obj")
