"""The Python client's fragment creation against the real app (issue 25, items 1 and 6): mesh uploads
go to ``POST /fragments:upload``, a unit slip comes back as ``ApiError`` 422 naming the field, and
``allow_implausible`` reaches the server from both creation methods."""

from __future__ import annotations

import httpx
import pytest

from services.client import ApiError, CatalogueClient

INERTIA = [[4e-6, 0, 0], [0, 3e-6, 0], [0, 0, 2e-6]]


class Recording(httpx.BaseTransport):
    """The test app's transport, recording each request's method and path."""

    def __init__(self, inner: httpx.BaseTransport) -> None:
        self.inner = inner
        self.seen: list[tuple[str, str]] = []

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        self.seen.append((request.method, request.url.path))
        return self.inner.handle_request(request)


@pytest.fixture
def cat(client, api_key):
    transport = Recording(client._transport)  # the TestClient's in-process transport to the app
    with CatalogueClient("http://testserver", api_key, transport=transport, retries=0) as c:
        yield c, transport


def test_mesh_uploads_use_the_upload_operation_and_carry_the_override(cat, example_mesh_bytes):
    c, transport = cat
    with pytest.raises(ApiError) as refused:
        c.create_fragment_from_mesh(example_mesh_bytes, filename="example.stl", length_unit="m",
                                    density_kg_m3=7800.0)
    assert refused.value.status == 422 and refused.value.field == "length_unit", refused.value
    assert "mm" in refused.value.message
    assert transport.seen == [("POST", "/fragments:upload")]
    huge = c.create_fragment_from_mesh(example_mesh_bytes, filename="example.stl", length_unit="m",
                                       density_kg_m3=7800.0, allow_implausible=True, tags=["client-huge"])
    try:
        assert huge.mass_kg == pytest.approx(0.045e9, rel=1e-6)
    finally:
        c.delete_fragment(huge.id)


def test_mass_properties_refused_or_overridden(cat):
    c, transport = cat
    body = {"name": "client-slip", "mass_kg": 0.045, "inertia_kg_m2": INERTIA, "density_kg_m3": 7.8,
            "material": "steel"}
    with pytest.raises(ApiError) as refused:
        c.create_fragment(**body)
    assert refused.value.status == 422 and refused.value.field == "density_kg_m3", refused.value
    assert "g/cm^3" in refused.value.message
    made = c.create_fragment(**body, allow_implausible=True)
    try:
        assert made.density_kg_m3 == 7.8
    finally:
        c.delete_fragment(made.id)
    assert transport.seen[:2] == [("POST", "/fragments"), ("POST", "/fragments")]
