"""``fragcat hazard submit | status | extend | fetch``: hazard studies on a catalogue server.

``submit CONFIG.toml`` sends the ``fragmodel hazard`` TOML (the same file, the same codec on the
server; a ``kind = "mesh"`` shape is uploaded as a catalogue fragment first) and prints the
study's id; ``--wait`` polls until it is done and prints the distances. ``fetch ID --out DIR``
writes the files ``fragmodel hazard`` writes (hazard.json, hazard.nc, members.parquet,
crossings.parquet, fig_*.png, report.html). Idempotent: the same file submitted again is the
same study.
"""

from __future__ import annotations

import json
import math
import sys

from services.api.batch import _client, one_line_errors

_UNITS = """\
Units: SI in every key of the TOML (m, m/s, kg, kg/m^3, s, J; angles in deg); the distances
printed are metres from the item's centre over the ground. See `fragmodel hazard --help` for
the sections and their defaults."""


def _server(p) -> None:
    p.add_argument("--api", required=True, help="the catalogue server, e.g. http://127.0.0.1:8000")
    p.add_argument("--key", default=None, help="API key (default: $FRAGCAT_API_KEY)")
    p.add_argument("--timeout-s", type=float, default=120.0, help="per-request timeout, s (default 120)")
    p.add_argument("--json", action="store_true", help="print the study as one JSON object on stdout")


def add_parsers(sub) -> None:
    """Register ``hazard`` and its actions on the ``fragcat`` subparsers."""
    import argparse

    h = sub.add_parser(
        "hazard",
        help="hazard studies of a detonation on the catalogue (submit, status, extend, fetch)",
        description=__doc__ + "\n" + _UNITS,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    hs = h.add_subparsers(dest="hazard_command", metavar="ACTION")
    p = hs.add_parser(
        "submit", help="submit a hazard TOML (prints the study id)", description=_UNITS, allow_abbrev=False
    )
    p.add_argument("config", metavar="CONFIG.toml", help="a fragmodel hazard study file")
    _server(p)
    p.add_argument("--n", type=int, default=None, metavar="N", help="members (overrides [ensemble] n)")
    p.add_argument(
        "--seed", type=int, default=None, metavar="S", help="root seed (overrides [ensemble] seed)"
    )
    p.add_argument("--wait", action="store_true", help="wait until the study is done, with a progress bar")
    p.set_defaults(func=cmd_submit)
    p = hs.add_parser("status", help="a study's status and distances", allow_abbrev=False)
    p.add_argument("id", type=int, help="the study's id")
    _server(p)
    p.set_defaults(func=cmd_status)
    p = hs.add_parser("extend", help="fly more members (the ones flown are kept)", allow_abbrev=False)
    p.add_argument("id", type=int, help="the study's id")
    p.add_argument("--additional", type=int, required=True, metavar="K", help="members to add")
    _server(p)
    p.add_argument("--wait", action="store_true", help="wait until the larger study is done")
    p.set_defaults(func=cmd_extend)
    p = hs.add_parser(
        "fetch", help="download a study's files (those of fragmodel hazard)", allow_abbrev=False
    )
    p.add_argument("id", type=int, help="the study's id")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created)")
    _server(p)
    p.set_defaults(func=cmd_fetch)
    h.set_defaults(func=lambda args: (h.print_help(sys.stderr), 2)[1])


def _m(v) -> str:
    return "not reached" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.4g} m"


def _report(client, study, args) -> int:
    from services.api.query import terminal_safe

    if args.json:
        print(study.model_dump_json())
        return 1 if study.status == "failed" else 0
    line = f"hazard study {study.id}: {study.status}, {study.n_done} of {study.n_requested} members"
    print(line + (f": {terminal_safe(study.error)}" if study.error else ""))
    if study.summary_n:
        s = client.hazard_summary(study.id)
        h = s.get("hfd_m") or {}
        ci = h.get("ci95") or [None, None]
        ci_s = "" if None in ci else f" (95 %: {ci[0]:.4g}-{ci[1]:.4g} m)"
        print(f"HFD (hazardous fragment distance) of {study.summary_n} members: {_m(h.get('value'))}{ci_s}")
        for label, key in (("TP-12 closed form", "tp12"), ("policy (DoD / 14 CFR 420)", "policy")):
            print(f"{label}: {_m((s.get(key) or {}).get('hfd_m'))}")
        for w in s.get("warnings") or []:
            print(f"warning: {terminal_safe(w)}")  # warnings name the user's shapes
    return 1 if study.status == "failed" else 0


@one_line_errors
def cmd_submit(args) -> int:
    with _client(args) as client:
        study = client.create_hazard_study(args.config, n=args.n, seed=args.seed)
        if not args.json:
            print(f"hazard study {study.id}: {study.status} ({study.url})", file=sys.stderr)
        if args.wait:
            client.progress = sys.stderr.isatty()
            study = client.wait_hazard_study(study, timeout_s=7 * 24 * 3600.0)
        return _report(client, study, args)


@one_line_errors
def cmd_status(args) -> int:
    with _client(args) as client:
        return _report(client, client.get_hazard_study(args.id), args)


@one_line_errors
def cmd_extend(args) -> int:
    with _client(args) as client:
        study = client.extend_hazard_study(args.id, args.additional)
        if args.wait:
            client.progress = sys.stderr.isatty()
            study = client.wait_hazard_study(study, timeout_s=7 * 24 * 3600.0)
        return _report(client, study, args)


@one_line_errors
def cmd_fetch(args) -> int:
    with _client(args) as client:
        paths = client.fetch_hazard_study(args.id, args.out)
    if args.json:
        print(json.dumps({"files": {k: str(v) for k, v in paths.items()}}))
    else:
        print(
            f"fragcat hazard fetch: {len(paths)} file(s) in {args.out}: {', '.join(sorted(paths))}",
            file=sys.stderr,
        )
    return 0
