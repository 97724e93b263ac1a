"""Stored ensemble specs become the version 2 ensemble tree, and their input hashes follow (issue 11).

The ``spec`` of an ensemble is now the tree of ``fragmodel.schema`` (the one shape of a TOML
``[ensemble]``, the ``POST /ensembles`` body and the stored spec: ``initial.angular_velocity_body_rad_s``,
``stop``, ``environment``, ``integrator``, ``output``, ``aero.rate_damping``), and the input hash is
computed from that canonical tree (``services.catalog.hashing.ensemble_input_hash``). Upgrade, for
every stored ensemble whose spec is version 1:

- the spec becomes ``fragmodel.schema.upgrade(spec)`` put through ``decode_ensemble`` (the codec's
  canonical form, what the service stores for the same request);
- the input hash is recomputed with the service's own function when the stored hash is
  reproduced from the stored v1 spec (fragment hash, table hash, spec, today's model version), so
  a resubmitted request, v1 or v2 body, finds the ensemble instead of creating a duplicate. A hash
  that does not reproduce (stored by an older model version, or a table whose moments were moved
  to the centre of mass when flown) cannot be found by any request today and is kept as it was;
- rows already at version 2 are left alone.

The batch jobs' input hashes (``input_hash("ensemble/batch", {"ensemble": <hash>, "start",
"stop"})``) are NOT rewritten: they are the identities of batches that ran. An extension queues
the member range ``n_requested..`` (never one that ran), so it neither re-runs nor duplicates a
finished batch whichever ensemble hash it derives from, and a resubmission queues nothing.

Reversal: no old copy is stored (``spec`` stays the one tree the service reads; a second column
would be a column the models do not have). The v1 spec is recomputed by :func:`to_v1`, the exact
inverse of ``upgrade`` on what the v1 service stored; the upgrade checks, row by row, that
``to_v1(upgraded) == stored v1 spec`` and logs the rows where it is not (a spec stored before a
field existed comes back with that field's default filled in). Downgrade writes ``to_v1(spec)``
and the v1 hash recomputed the same way (when the v2 hash reproduces), so rows created after the
upgrade go back to v1 too.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-20 17:30:00+00:00
"""

from __future__ import annotations

import copy
import logging
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

log = logging.getLogger("alembic.runtime.migration")

_ensembles = sa.table(
    "ensembles",
    sa.column("id", sa.Integer),
    sa.column("fragment_id", sa.Integer),
    sa.column("aero_database_id", sa.Integer),
    sa.column("spec", sa.JSON),
    sa.column("input_hash", sa.String),
)
_fragments = sa.table("fragments", sa.column("id", sa.Integer), sa.column("input_hash", sa.String))
_aero = sa.table("aero_databases", sa.column("id", sa.Integer), sa.column("input_hash", sa.String))


def _fixed(value) -> dict | None:
    """A v1 distribution dict: v2 writes a fixed value as a plain number."""
    if value is None or isinstance(value, dict):
        return copy.deepcopy(value)
    return {"kind": "fixed", "value": float(value)}


def to_v1(tree: dict) -> dict:
    """The version 1 stored spec (``EnsembleSpec.to_dict`` before issue 11) of a canonical v2 tree."""
    t = copy.deepcopy(tree)
    ini = t["initial"]
    aero = dict(t["aero"])
    rate_damping = bool(aero.pop("rate_damping", False))
    if aero.get("kind") == "table":
        aero = {k: aero[k] for k in ("kind", "method", "mach", "step_alpha_deg", "reference_area_m2",
                                     "reference_length_m") if k in aero}
    out = t["output"]
    return {
        "version": 1,
        "n": t["n"],
        "seed": t["seed"],
        "label": t["label"],
        "initial": {
            "position_m": ini["position_m"],
            "velocity_m_s": ini["velocity_m_s"],
            "quaternion": ini["quaternion"],
            "omega_body_rad_s": ini["angular_velocity_body_rad_s"],
        },
        "attitude": t["attitude"],
        "angular_speed_deg_s": _fixed(t["angular_speed_deg_s"]),
        "speed_sigma_m_s": t["speed_sigma_m_s"],
        "direction_cone_deg": t["direction_cone_deg"],
        "scale": _fixed(t["scale"]),
        "aero": aero,
        "config": {
            "stops": t["stop"],
            "environment": t["environment"],
            "integrator": t["integrator"],
            "rate_damping": rate_damping,
            "drift_stations_m": out["drift_stations_m"],
            "history_every": out["history_every"],
        },
    }


def to_v2(spec: dict) -> dict:
    """The canonical v2 tree of a stored v1 spec (the codec's ``upgrade``, then its canonical form)."""
    from fragmodel import schema

    return schema.decode_ensemble(schema.upgrade(copy.deepcopy(spec)), where="spec")


def _hash(tree: dict, fragment_hash: str, aero_hash: str | None) -> str:
    from services.catalog.hashing import ensemble_input_hash

    return ensemble_input_hash(fragment_hash=fragment_hash, aero_hash=aero_hash, tree=tree)


def _rows(bind):
    frag = dict(bind.execute(sa.select(_fragments.c.id, _fragments.c.input_hash)).all())
    aero = dict(bind.execute(sa.select(_aero.c.id, _aero.c.input_hash)).all())
    q = sa.select(_ensembles.c.id, _ensembles.c.fragment_id, _ensembles.c.aero_database_id,
                  _ensembles.c.spec, _ensembles.c.input_hash).order_by(_ensembles.c.id)
    for row in bind.execute(q).all():
        aero_hash = aero.get(row.aero_database_id) if row.aero_database_id is not None else None
        yield row, frag.get(row.fragment_id), aero_hash


def _rewrite(version_from: int, convert, check_round_trip) -> None:
    bind = op.get_bind()
    taken = set(bind.execute(sa.select(_ensembles.c.input_hash)).scalars())
    changed = rehashed = kept = inexact = 0
    for row, fragment_hash, aero_hash in list(_rows(bind)):
        spec = row.spec
        if not isinstance(spec, dict) or spec.get("version") != version_from:
            continue
        new_spec = convert(spec)
        if check_round_trip is not None and check_round_trip(new_spec) != spec:
            # e.g. a spec stored before a field existed: the downgrade gives it back with that
            # field's default filled in (what the v1 reader made of it anyway), not key for key
            inexact += 1
            log.warning("ensemble %s: a downgrade restores its v1 spec with defaults filled in", row.id)
        new_hash = row.input_hash
        if fragment_hash is not None and _hash(spec, fragment_hash, aero_hash) == row.input_hash:
            candidate = _hash(new_spec, fragment_hash, aero_hash)
            if candidate not in taken:
                new_hash = candidate
                rehashed += 1
            else:
                log.warning("ensemble %s: its new input hash is another ensemble's; hash kept", row.id)
        else:
            kept += 1
        taken.discard(row.input_hash)
        taken.add(new_hash)
        bind.execute(
            _ensembles.update()
            .where(_ensembles.c.id == row.id)
            .values(spec=new_spec, input_hash=new_hash)
        )
        changed += 1
    log.info(
        "ensemble specs v%s -> v%s: %d rewritten, %d rehashed, %d hashes kept (not reproducible: an "
        "older model version or moments moved when flown), %d not restorable key for key",
        version_from, 2 if version_from == 1 else 1, changed, rehashed, kept, inexact,
    )


def upgrade() -> None:
    _rewrite(1, to_v2, to_v1)


def downgrade() -> None:
    _rewrite(2, to_v1, None)
