"""A study flown in batches and assembled (how the catalogue runs it, issue 24) is the study
run in one piece: members in any grouping, stored as .npz and read back, give the same
hazard.json (every key but the wall times) and the same members, bit for bit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fragmodel.hazard.config import parse_hazard
from fragmodel.hazard.result import HazardMembers
from fragmodel.hazard.run import assemble_result, build_shapes, fly_members, run_hazard

from .test_run import CYL

pytestmark = pytest.mark.filterwarnings("ignore::fragmodel.aero.table.MachClampWarning")


def _summary(result) -> dict:
    s = result.to_summary()
    s.pop("timing_s")
    return s


def _batched(cfg, bounds):
    source, grid = cfg.source_object(), cfg.grid_object()
    shapes = build_shapes(cfg)
    parts = []
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        m, _ = fly_members(cfg, source, shapes, grid, np.arange(a, b), workers=1)
        parts.append(HazardMembers.from_npz_bytes(m.to_npz_bytes()))  # as stored by a batch job
    members = HazardMembers.concat(parts)
    # the stored canonical tree decoded again, as a worker does
    return assemble_result(parse_hazard(cfg.to_dict()), members, [s.info for s in shapes])


@pytest.fixture(scope="module")
def whole():
    return run_hazard(parse_hazard(CYL), progress=False, workers=2)


@pytest.mark.parametrize("bounds", [(0, 7, 64, 90, 120), (0, 120)])
def test_batches_assemble_to_the_one_piece_study(whole, bounds):
    cfg = parse_hazard(CYL)
    batched = _batched(cfg, bounds)
    assert _summary(batched) == _summary(whole)
    for f in dataclasses.fields(HazardMembers):
        a, b = getattr(whole.members, f.name), getattr(batched.members, f.name)
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), f.name


def test_members_npz_round_trip_is_exact():
    cfg = parse_hazard({**CYL, "ensemble": {"n": 20, "seed": 2}})
    m, _ = fly_members(
        cfg, cfg.source_object(), build_shapes(cfg), cfg.grid_object(), np.arange(20), workers=1
    )
    back = HazardMembers.from_npz_bytes(m.to_npz_bytes())
    for f in dataclasses.fields(HazardMembers):
        a, b = getattr(m, f.name), getattr(back, f.name)
        assert a.dtype.kind == b.dtype.kind and np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), f.name
    with pytest.raises(ValueError, match="lacks"):
        import io

        buf = io.BytesIO()
        np.savez(buf, member=np.arange(3))
        HazardMembers.from_npz_bytes(buf.getvalue())


def test_a_catalogue_shape_needs_the_catalogue():
    cfg = parse_hazard({**CYL, "shapes": [{"kind": "catalogue", "fragment_id": 3, "aero_database_id": 4}]})
    assert cfg.shapes[0].name == "fragment-3" and cfg.to_dict()["shapes"][0]["aero_database_id"] == 4
    assert parse_hazard(cfg.to_dict()) == cfg
    with pytest.raises(
        ValueError, match=r"shapes\[0\]: kind 'catalogue' \(fragment 3\).*fragcat hazard submit"
    ):
        build_shapes(cfg)


@pytest.mark.parametrize(
    ("shape", "message"),
    [
        ({"kind": "catalogue"}, r"shapes\[0\]\.fragment_id: missing"),
        ({"kind": "catalogue", "fragment_id": 0}, r"shapes\[0\]\.fragment_id"),
        (
            {"kind": "catalogue", "fragment_id": 2, "density_kg_m3": 7000.0},
            r"shapes\[0\]\.density_kg_m3: does not",
        ),
        ({"kind": "example", "fragment_id": 2}, r"shapes\[0\]\.fragment_id: applies to kind 'catalogue'"),
    ],
)
def test_catalogue_shape_refusals_name_the_key(shape, message):
    with pytest.raises(ValueError, match=message):
        parse_hazard({**CYL, "shapes": [shape]})
