"""Is the service responsive while a large mesh upload computes its geometry? (issue 25, item 10)

Starts ``fragcat serve`` (embedded: SQLite, local pool) in a temporary directory, uploads an
icosphere of 81,920 faces (about 20 s of geometry) and, meanwhile, polls ``GET /health`` and
``GET /fragments`` every 0.25 s, recording each answer's latency. Then sends a 327,680-face mesh,
which must be refused (413) before any geometry. Prints one JSON object.

    .venv/bin/python bench/bench_upload_responsiveness.py [--subdivisions 6]
"""

from __future__ import annotations

import argparse
import io
import json
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.client.embedded import EmbeddedServer  # noqa: E402


def stl(subdivisions: int, radius_mm: float = 20.0) -> bytes:
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius_mm)
    buf = io.BytesIO()
    mesh.export(buf, file_type="stl")
    return buf.getvalue()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subdivisions", type=int, default=6, help="icosphere subdivisions (6: 81,920 faces)")
    args = ap.parse_args()
    srv = EmbeddedServer(Path(tempfile.mkdtemp(prefix="upload-bench-"))).start()
    try:
        big = stl(args.subdivisions)
        huge = stl(7)
        latencies: dict[str, list[float]] = {"/health": [], "/fragments": []}
        done = threading.Event()

        def poll():
            with httpx.Client(base_url=srv.url, timeout=120) as c:
                while not done.is_set():
                    for path in latencies:
                        t = time.perf_counter()
                        c.get(path).raise_for_status()
                        latencies[path].append(time.perf_counter() - t)
                    time.sleep(0.25)

        poller = threading.Thread(target=poll, daemon=True)
        with httpx.Client(base_url=srv.url, timeout=600, headers={"X-API-Key": srv.key}) as c:
            poller.start()
            time.sleep(1.0)
            t = time.perf_counter()
            r = c.post("/fragments:upload", files={"mesh": ("big.stl", big, "model/stl")},
                       data={"length_unit": "mm", "density_kg_m3": "7800"})
            upload_s = time.perf_counter() - t
            done.set()
            poller.join()
            t = time.perf_counter()
            refused = c.post("/fragments:upload", files={"mesh": ("huge.stl", huge, "model/stl")},
                             data={"length_unit": "mm", "density_kg_m3": "7800"})
            refused_s = time.perf_counter() - t
        out = {
            "faces": (len(big) - 84) // 50, "upload_status": r.status_code, "upload_s": round(upload_s, 2),
            "refused_faces": (len(huge) - 84) // 50, "refused_status": refused.status_code,
            "refused_s": round(refused_s, 3),
        }
        for path, xs in latencies.items():
            out[path] = {"n": len(xs), "median_s": round(statistics.median(xs), 4),
                         "max_s": round(max(xs), 3)}
        print(json.dumps(out))
    finally:
        srv.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
