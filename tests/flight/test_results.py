"""BatchResult.concat and BatchResult.slice: a batch flown in parts and joined, or flown whole and
cut, equals the same members flown whole (every member is integrated on its own)."""

from __future__ import annotations

import numpy as np
import pytest

from fragmodel.flight import BatchResult, Body, FlightConfig, StopConditions, fly_batch
from fragmodel.flight.state import STATE_SIZE
from fragmodel.frames import random_quaternions

from .conftest import linear_field, table_5_1_inertia

CFG = FlightConfig(stops=StopConditions(horizontal_speed_m_s=1500.0), drift_stations_m=(10.0, 30.0),
                   history_every=50)


def _states(n, seed=7):
    rng = np.random.default_rng(seed)
    y = np.zeros((n, STATE_SIZE))
    y[:, 3] = 2500.0
    y[:, 6:10] = random_quaternions(rng, n)
    y[:, 10:13] = rng.normal(scale=500.0, size=(n, 3))
    return y


def _assert_same_members(got: BatchResult, ref: BatchResult, what: str) -> None:
    assert len(got) == len(ref), what
    for k in BatchResult.member_fields():
        a, b = np.asarray(getattr(got, k)), np.asarray(getattr(ref, k))
        assert a.dtype == b.dtype and a.shape == b.shape, (what, k, a.dtype, b.dtype, a.shape, b.shape)
        np.testing.assert_array_equal(a, b, err_msg=f"{what}: {k}")
    np.testing.assert_array_equal(got.stations_m, ref.stations_m, err_msg=what)
    np.testing.assert_array_equal(got.stop_reason, ref.stop_reason, err_msg=what)
    assert (got.histories is None) == (ref.histories is None), what
    if ref.histories is not None:
        assert len(got.histories) == len(ref.histories), what
        for i, (h, r) in enumerate(zip(got.histories, ref.histories, strict=True)):
            np.testing.assert_array_equal(h, r, err_msg=f"{what}: history {i}")


@pytest.fixture(scope="module")
def whole():
    body = Body(0.045, table_5_1_inertia())
    y = _states(11)
    scale = np.linspace(0.8, 1.3, 11)
    return body, y, scale, fly_batch(body, linear_field(), y, CFG, scale=scale, workers=1, progress=False)


def test_member_fields_are_every_per_member_array(whole):
    *_, res = whole
    names = BatchResult.member_fields()
    assert "stop_code" in names and "station_time_s" in names and "rejected_steps" in names
    assert not {"stations_m", "histories", "kernel", "kernel_note", "parallel"} & set(names)
    for k in names:
        assert np.asarray(getattr(res, k)).shape[0] == len(res), k


def test_concat_of_parts_flown_apart_equals_the_batch_flown_whole(whole):
    body, y, scale, ref = whole
    cuts = [0, 1, 5, 5, 11]  # an empty part too
    parts = [fly_batch(body, linear_field(), y[a:b], CFG, scale=scale[a:b], workers=1, progress=False)
             for a, b in zip(cuts[:-1], cuts[1:], strict=True) if b > a]
    got = BatchResult.concat(parts)
    _assert_same_members(got, ref, "concat of parts")
    assert got.kernel == ref.kernel and got.parallel == ref.parallel == "none"
    assert len(got) == 11 and got.member(7).to_dict() == ref.member(7).to_dict()


def test_slice_equals_the_members_flown_alone(whole):
    body, y, scale, ref = whole
    for a, b in ((0, 11), (3, 8), (10, 11), (4, 4)):
        got = ref.slice(a, b)
        if b > a:
            alone = fly_batch(body, linear_field(), y[a:b], CFG, scale=scale[a:b], workers=1, progress=False)
            _assert_same_members(got, alone, f"slice({a}, {b})")
        else:
            assert len(got) == 0 and got.histories == [] and got.station_drift_m.shape == (0, 2)
    cut = ref.slice(2, 6)
    cut.position_m[:] = 0.0
    cut.histories[0][:] = 0.0
    assert np.all(ref.position_m[2:6, 0] > 0), "a slice is a copy: writing into it leaves the batch alone"
    assert np.any(ref.histories[2] != 0.0), "a slice's histories are copies"


def test_slice_then_concat_round_trips(whole):
    *_, ref = whole
    _assert_same_members(BatchResult.concat([ref.slice(0, 4), ref.slice(4, 4), ref.slice(4, 11)]), ref,
                         "round trip")


def test_concat_records_mixed_runs_and_drops_partial_histories(whole):
    *_, ref = whole
    a, b = ref.slice(0, 3), ref.slice(3, 11)
    b.parallel, b.kernel_note = "processes", "a note"
    b.histories = None
    got = BatchResult.concat([a, b])
    assert got.parallel == "none+processes" and got.kernel == ref.kernel and got.kernel_note == "a note"
    assert got.histories is None, "histories only when every part has them"
    np.testing.assert_array_equal(got.position_m, ref.position_m)


@pytest.mark.parametrize("call,match", [
    (lambda r: BatchResult.concat([]), "at least one part"),
    (lambda r: BatchResult.concat([r, {"position_m": 1}]), "part 1 is a dict"),
    (lambda r: r.slice(-1, 3), "0 <= a <= b"),
    (lambda r: r.slice(5, 3), "0 <= a <= b"),
    (lambda r: r.slice(0, 12), "0 <= a <= b <= 11"),
    (lambda r: r.slice(0.0, 3), "integers"),
])
def test_bad_parts_and_bounds_are_refused(whole, call, match):
    *_, ref = whole
    with pytest.raises(ValueError, match=match):
        call(ref)


def test_concat_refuses_parts_with_other_stations(whole):
    body, y, scale, ref = whole
    other = fly_batch(body, linear_field(), y[:2], FlightConfig(stops=CFG.stops, drift_stations_m=(10.0,)),
                      workers=1, progress=False)
    with pytest.raises(ValueError, match="part 1 has drift stations"):
        BatchResult.concat([ref, other])
