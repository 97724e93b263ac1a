"""A hazard study through the catalogue in Celery mode against ``fragmodel hazard`` (issue 24).

The description of ``examples/hazard-cylinder.toml`` (``--n`` members, its seed) is posted to
``/hazard-studies`` of a catalogue whose flights run on two ``fragcat worker --concurrency 1``
processes (Redis broker, PostgreSQL); the wall time from POST to ``done`` is measured, then the
same study is run by the library (``run_hazard`` on both cores, ``write_hazard_outputs`` without
figures) and the two hazard.json are compared key by key (all but the wall times, the TOML
file's name and the file list). Prints both times and EQUAL or the keys that differ.

Needs PostgreSQL at 127.0.0.1:5432 (user postgres, trust) and redis-server on PATH (a private
one is started). Uses a throw-away database.

    .venv/bin/python bench/bench_hazard_catalogue.py --n 100000 \
        --json bench/results/hazard_catalogue_100k.json
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.hazard.helpers import comparable, library_json  # noqa: E402
from tests.worker.conftest import Fleet  # noqa: E402


def main() -> int:
    from fragmodel.tomlfile import read_toml_file

    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter, allow_abbrev=False
    )
    ap.add_argument("--n", type=int, default=100_000, help="members (simulated fragments)")
    ap.add_argument("--config", default="examples/hazard-cylinder.toml", help="hazard TOML")
    ap.add_argument(
        "--batch", type=int, default=None, help="FRAGCAT_HAZARD_BATCH_SIZE (default: the service's)"
    )
    ap.add_argument("--workers", type=int, default=2, help="fragcat worker processes (concurrency 1 each)")
    ap.add_argument("--skip-library", action="store_true", help="do not run the library for the comparison")
    ap.add_argument("--json", default=None, help="write the figures here")
    args = ap.parse_args()

    tree = read_toml_file(Path(args.config), "hazard study")
    tree["ensemble"] = {**tree.get("ensemble", {}), "n": args.n}
    out: dict = {"n": args.n, "config": args.config, "workers": args.workers}
    with tempfile.TemporaryDirectory(prefix="bench-hazard-") as tmp:
        tmp_path = Path(tmp)
        extra = {} if args.batch is None else {"hazard_batch_size": args.batch}
        fleet = Fleet(("127.0.0.1", 5432), tmp_path, max_hazard_members=max(args.n, 1_000_000), **extra)
        try:
            client = fleet.start_api()
            for _ in range(args.workers):
                fleet.worker(concurrency=1).wait_ready()
            t0 = time.perf_counter()
            r = client.post("/hazard-studies", json=tree)
            assert r.status_code == 202, r.text
            url = r.json()["url"]
            last = -1
            while True:
                body = client.get(url).json()
                if body["status"] in ("done", "failed"):
                    break
                if body["n_done"] != last:
                    last = body["n_done"]
                    print(
                        f"  {time.perf_counter() - t0:7.1f} s  {body['status']:8s} "
                        f"{last} of {body['n_requested']}",
                        file=sys.stderr,
                        flush=True,
                    )
                time.sleep(2.0)
            wall = time.perf_counter() - t0
            assert body["status"] == "done", body
            summary = client.get(body["summary_url"]).json()
            out.update(
                catalogue_wall_s=wall,
                catalogue_compute_s=body["compute_time_s"],
                catalogue_hfd_m=summary["hfd_m"],
                catalogue_timing_s=summary.get("timing_s"),
            )
            print(
                f"catalogue: {args.n} members in {wall:.1f} s on {args.workers} workers "
                f"(HFD {summary['hfd_m']['value']:.1f} m, 95 % {summary['hfd_m']['ci95']})"
            )
        finally:
            fleet.close()
        if not args.skip_library:
            t0 = time.perf_counter()
            local = library_json(tree, tmp_path / "local", workers=2)
            lib_wall = time.perf_counter() - t0
            a, b = comparable(summary), comparable(local)
            differ = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
            out.update(library_wall_s=lib_wall, equal=not differ, differing_keys=differ)
            print(
                f"library:   {args.n} members in {lib_wall:.1f} s on 2 cores (fragmodel hazard, no figures)"
            )
            print(
                "hazard.json: EQUAL (every key but timing_s, study_file, outputs)"
                if not differ
                else f"hazard.json: DIFFER in {differ}"
            )
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
    return 0 if out.get("equal", True) else 1


if __name__ == "__main__":
    sys.exit(main())
