"""API keys (only the SHA-256 of a key is stored; the key itself is shown once at creation) and
the audit log of every write request (which key did what, when, with what answer)."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import Boolean, Index, Integer, String, false, func
from sqlalchemy.orm import Mapped, mapped_column

from services.catalog.db import Base, UTCDateTime


class ApiKey(Base):
    __tablename__ = "api_keys"
    __table_args__ = {"sqlite_autoincrement": True}  # ids are never reused (migration 0002)

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(100), unique=True)
    key_sha256: Mapped[str] = mapped_column(String(64), unique=True)
    prefix: Mapped[str] = mapped_column(String(16))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), server_default=func.now())
    revoked_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    #: an admin key may rename and delete every key's data (migration 0007)
    is_admin: Mapped[bool] = mapped_column(Boolean(), server_default=false(), default=False)


class AuditEntry(Base):
    """One write request (POST, PUT, PATCH, DELETE): the key's name (None when no valid key was
    given), the method, the path, the answer's status and the resource it created or touched."""

    __tablename__ = "audit_log"
    __table_args__ = (Index("ix_audit_log_key_name_at", "key_name", "at"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    at: Mapped[datetime] = mapped_column(UTCDateTime(), server_default=func.now())
    key_name: Mapped[str | None] = mapped_column(String(100))
    method: Mapped[str] = mapped_column(String(8))
    path: Mapped[str] = mapped_column(String(500))
    status_code: Mapped[int] = mapped_column(Integer())
    #: the Location of a created resource (``/fragments/12``), when the answer gave one
    location: Mapped[str | None] = mapped_column(String(500))
    client: Mapped[str | None] = mapped_column(String(100))
