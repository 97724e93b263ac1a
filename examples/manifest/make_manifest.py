"""Write the example campaign: 12 synthetic fragments (chunky, plate, rod; 1.5 to 4 cm) as
binary STL files in millimetres under meshes/, and manifest.csv listing them.

    .venv/bin/python examples/manifest/make_manifest.py      # rewrites meshes/ and manifest.csv

The meshes come from ``fragmodel.geometry.shapes.synthetic_fragment`` (seeded, so the files are
the same on every run on one platform), at most 600 faces each (~30 kB) to keep the example
small and its tables quick. Steel; three rows use per-row overrides (n, speed_m_s, stop).
"""

from __future__ import annotations

import csv
from pathlib import Path

from fragmodel.geometry.shapes import synthetic_fragment

HERE = Path(__file__).resolve().parent
#: (kind, characteristic length in mm, seed, overrides)
FRAGMENTS = [
    ("chunky", 15, 1, {}),
    ("chunky", 20, 2, {}),
    ("chunky", 30, 3, {}),
    ("chunky", 40, 4, {"n": "60"}),
    ("plate", 15, 5, {}),
    ("plate", 20, 6, {}),
    ("plate", 30, 7, {"speed_m_s": "2000"}),
    ("plate", 40, 8, {}),
    ("rod", 15, 9, {}),
    ("rod", 20, 10, {}),
    ("rod", 30, 11, {}),
    ("rod", 40, 12, {"stop": "horizontal_speed_m_s=800;time_s=2"}),
]
FIELDS = ["name", "mesh", "length_unit", "material", "density_kg_m3", "tags", "n", "speed_m_s", "stop"]


def main() -> None:
    meshes = HERE / "meshes"
    meshes.mkdir(exist_ok=True)
    rows = []
    for kind, length_mm, seed, over in FRAGMENTS:
        name = f"{kind}-{length_mm}mm"
        mesh = synthetic_fragment(seed, length_mm / 1000.0, kind=kind, max_faces=600)
        mesh.apply_scale(1000.0)  # metres -> millimetres, the manifest's length_unit
        path = meshes / f"{name}.stl"
        mesh.export(path, file_type="stl")
        rows.append(
            {
                "name": name,
                "mesh": f"meshes/{path.name}",
                "length_unit": "mm",
                "material": "steel",
                "density_kg_m3": "",
                "tags": f"{kind};example",
                **{k: over.get(k, "") for k in ("n", "speed_m_s", "stop")},
            }
        )
    with open(HERE / "manifest.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {len(rows)} meshes and {HERE / 'manifest.csv'}")


if __name__ == "__main__":
    main()
