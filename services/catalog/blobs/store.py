"""Content-addressed blob store: bytes are named by their SHA-256 and never change.

Local layout (AiiDA's idea): ``<blob_dir>/ab/cdef...`` for the hash ``abcdef...``; a write goes
to a temporary file in the same directory and is renamed into place, so a reader never sees a
partial blob and two writers of the same bytes do not conflict. The ``blobs`` table keeps hash,
size and media type; large arrays are stored here, never in JSON columns.

``s3://bucket/prefix`` locations use boto3 (optional; endpoint ``FRAGCAT_S3_ENDPOINT_URL`` for
S3-compatible stores such as MinIO).
"""

from __future__ import annotations

import hashlib
import io
import os
import tempfile
from pathlib import Path
from typing import Protocol

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from services.catalog.blobs.models import Blob
from services.catalog.db import insert_or_skip

NPZ_MEDIA_TYPE = "application/x-npz"


class BlobNotFound(LookupError):
    """A blob row exists (or was asked for) but its bytes are missing from the store.

    A server fault, not bad input: the catalogue says the blob exists, so the store the server is
    configured with (``location``) is the wrong one or lost files. ``sha256`` names the blob.
    """

    def __init__(self, sha256: str, location: str) -> None:
        super().__init__(f"blob {sha256} is missing from {location}")
        self.sha256 = sha256
        self.location = location

    def __reduce__(self):  # picklable across the process pool
        return (type(self), (self.sha256, self.location))


class BlobBackend(Protocol):
    def put(self, sha256: str, data: bytes) -> None: ...
    def get(self, sha256: str) -> bytes: ...
    def exists(self, sha256: str) -> bool: ...
    def check(self) -> None: ...
    def probe(self, sha256: str) -> None: ...
    @property
    def location(self) -> str: ...


class LocalBlobBackend:
    """Blobs under a local (or shared network) directory."""

    def __init__(self, root: str | os.PathLike) -> None:
        self.root = Path(root)

    @property
    def location(self) -> str:
        """The directory as an absolute path (what an operator must compare with FRAGCAT_BLOB_DIR)."""
        return str(self.root.resolve())

    def path(self, sha256: str) -> Path:
        return self.root / sha256[:2] / sha256[2:]

    def put(self, sha256: str, data: bytes) -> None:
        target = self.path(sha256)
        if target.exists():
            return
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=".tmp-")
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, target)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def get(self, sha256: str) -> bytes:
        try:
            return self.path(sha256).read_bytes()
        except FileNotFoundError:
            raise BlobNotFound(sha256, self.location) from None

    def exists(self, sha256: str) -> bool:
        return self.path(sha256).exists()

    def probe(self, sha256: str) -> None:
        """Raise BlobNotFound unless the blob's file exists and its first byte can be read."""
        try:
            with open(self.path(sha256), "rb") as fh:
                fh.read(1)
        except FileNotFoundError:
            raise BlobNotFound(sha256, self.location) from None

    def check(self) -> None:
        """Raise OSError unless the directory is writable."""
        self.root.mkdir(parents=True, exist_ok=True)
        if not os.access(self.root, os.W_OK):
            raise OSError(f"blob directory {self.root} is not writable")


class S3BlobBackend:
    """Blobs in an S3-compatible bucket, keys ``<prefix>/ab/cdef...``."""

    def __init__(self, url: str, endpoint_url: str | None = None) -> None:
        try:
            import boto3  # noqa: PLC0415 - optional dependency
        except ImportError:
            raise ValueError(
                f"FRAGCAT_BLOB_DIR={url} needs boto3, which is not installed "
                "(pip install boto3), or use a local directory"
            ) from None
        rest = url[len("s3://") :]
        self.bucket, _, prefix = rest.partition("/")
        if not self.bucket:
            raise ValueError(f"FRAGCAT_BLOB_DIR={url}: no bucket name (expected s3://bucket/prefix)")
        self.prefix = prefix.strip("/")
        self.client = boto3.client("s3", endpoint_url=endpoint_url)

    @property
    def location(self) -> str:
        return f"s3://{self.bucket}/{self.prefix}"

    def key(self, sha256: str) -> str:
        name = f"{sha256[:2]}/{sha256[2:]}"
        return f"{self.prefix}/{name}" if self.prefix else name

    def put(self, sha256: str, data: bytes) -> None:
        if not self.exists(sha256):
            self.client.put_object(Bucket=self.bucket, Key=self.key(sha256), Body=data)

    def get(self, sha256: str) -> bytes:
        try:
            return self.client.get_object(Bucket=self.bucket, Key=self.key(sha256))["Body"].read()
        except self.client.exceptions.NoSuchKey:
            raise BlobNotFound(sha256, self.location) from None

    def exists(self, sha256: str) -> bool:
        try:
            self.client.head_object(Bucket=self.bucket, Key=self.key(sha256))
            return True
        except Exception:  # botocore ClientError 404
            return False

    def check(self) -> None:
        self.client.head_bucket(Bucket=self.bucket)

    def probe(self, sha256: str) -> None:
        if not self.exists(sha256):
            raise BlobNotFound(sha256, self.location)


def make_backend(location: str, endpoint_url: str | None = None) -> BlobBackend:
    """The backend for a ``FRAGCAT_BLOB_DIR`` value (a directory or ``s3://bucket/prefix``)."""
    if location.startswith("s3://"):
        return S3BlobBackend(location, endpoint_url)
    return LocalBlobBackend(location)


class BlobStore:
    """Blob bytes in a backend plus their rows in the ``blobs`` table."""

    def __init__(self, backend: BlobBackend) -> None:
        self.backend = backend

    def put(self, *, session: Session, data: bytes, media_type: str) -> str:
        """Store ``data`` (idempotent) and return its SHA-256 hex; the row joins ``session``'s
        transaction (``INSERT ... ON CONFLICT DO NOTHING``), the bytes are written first."""
        sha = hashlib.sha256(data).hexdigest()
        self.backend.put(sha, data)
        values = {"sha256": sha, "size_bytes": len(data), "media_type": media_type}
        session.execute(insert_or_skip(session, Blob, index_elements=["sha256"]).values(**values))
        return sha

    def get(self, sha256: str) -> bytes:
        return self.backend.get(sha256)

    def row(self, *, session: Session, sha256: str) -> Blob | None:
        return session.scalar(select(Blob).where(Blob.sha256 == sha256))

    def check_known(self, *, session: Session) -> dict:
        """Is the store the one the catalogue was written to? Reads the newest and the oldest blob
        the ``blobs`` table records (a relative or wrong FRAGCAT_BLOB_DIR has neither); raises
        BlobNotFound naming the first one missing. Returns what was checked."""
        newest = session.scalar(select(Blob.sha256).order_by(Blob.created_at.desc(), Blob.sha256).limit(1))
        if newest is None:
            return {"known_blobs_checked": 0}
        oldest = session.scalar(select(Blob.sha256).order_by(Blob.created_at.asc(), Blob.sha256).limit(1))
        shas = [newest] if oldest in (None, newest) else [newest, oldest]
        for sha in shas:
            self.backend.probe(sha)
        return {"known_blobs_checked": len(shas)}

    # Arrays: one .npz per blob, the database keeps only what is queried.
    def put_arrays(self, *, session: Session, arrays: dict[str, np.ndarray]) -> str:
        buf = io.BytesIO()
        np.savez(buf, **arrays)  # type: ignore[arg-type]  # numpy's stub reads **kwds as allow_pickle
        return self.put(session=session, data=buf.getvalue(), media_type=NPZ_MEDIA_TYPE)

    def get_arrays(self, sha256: str) -> dict[str, np.ndarray]:
        with np.load(io.BytesIO(self.get(sha256)), allow_pickle=False) as npz:
            return {k: npz[k] for k in npz.files}
