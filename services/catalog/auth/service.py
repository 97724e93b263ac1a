"""API keys: create (the key is returned once, only its SHA-256 is stored), verify, revoke;
ownership of the data a key wrote, and the audit log of write requests.

Ownership: every fragment, coefficient table, ensemble and hazard study records the name of the
key that created it (``owner_key``). Renaming or deleting data of another key needs an admin key
(``fragcat apikey create --admin`` / ``fragcat apikey admin --name N``); so does data stored
before ownership was recorded (``owner_key`` NULL), which no key can claim.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets

from sqlalchemy import select
from sqlalchemy.orm import Session

from services.catalog.auth.models import ApiKey, AuditEntry
from services.catalog.db import utcnow
from services.catalog.errors import Conflict, Forbidden, Invalid, NotFound

KEY_PREFIX = "fc_"


def hash_key(key: str) -> str:
    """SHA-256 hex of a key. Keys are 32 random bytes, so a plain hash is enough (no brute force)."""
    return hashlib.sha256(key.encode()).hexdigest()


def create_key(*, session: Session, name: str, admin: bool = False) -> str:
    """Create a key named ``name`` (an admin key if ``admin``); returns the plain key (shown once,
    never stored)."""
    name = (name or "").strip()
    if not name or len(name) > 100:
        raise Invalid("an API key needs a name of 1-100 characters", field="name")
    if session.scalar(select(ApiKey.id).where(ApiKey.name == name)) is not None:
        raise Conflict(f"an API key named {name!r} already exists")
    key = KEY_PREFIX + secrets.token_urlsafe(32)
    session.add(ApiKey(name=name, key_sha256=hash_key(key), prefix=key[:10], is_admin=bool(admin)))
    session.flush()
    return key


def verify_key(*, session: Session, key: str) -> str | None:
    """The name of the valid (not revoked) key ``key``, else None."""
    digest = hash_key(key)
    row = session.scalar(select(ApiKey).where(ApiKey.key_sha256 == digest, ApiKey.revoked_at.is_(None)))
    if row is None or not hmac.compare_digest(row.key_sha256, digest):
        return None
    return row.name


def revoke_key(*, session: Session, name: str) -> None:
    row = session.scalar(select(ApiKey).where(ApiKey.name == name))
    if row is None:
        raise NotFound(f"no API key named {name!r}")
    row.revoked_at = utcnow()


def list_keys(*, session: Session) -> list[ApiKey]:
    return list(session.scalars(select(ApiKey).order_by(ApiKey.id)))


def set_admin(*, session: Session, name: str, admin: bool) -> None:
    """Make the key ``name`` an admin key (or take that away)."""
    row = session.scalar(select(ApiKey).where(ApiKey.name == name))
    if row is None:
        raise NotFound(f"no API key named {name!r}")
    row.is_admin = bool(admin)


def is_admin(*, session: Session, name: str) -> bool:
    """Whether the (valid) key ``name`` is an admin key."""
    return bool(session.scalar(
        select(ApiKey.is_admin).where(ApiKey.name == name, ApiKey.revoked_at.is_(None))
    ))


def check_owner(*, session: Session, owner_key: str | None, key_name: str, what: str) -> None:
    """Forbidden (403) unless ``key_name`` wrote the data (``owner_key``) or is an admin key.

    ``what`` names the data in the message ("fragment 12"). Data without a recorded owner (stored
    before migration 0007) needs an admin key."""
    if owner_key is not None and owner_key == key_name:
        return
    if is_admin(session=session, name=key_name):
        return
    whose = f"key {owner_key!r}" if owner_key is not None else "no recorded key (stored before ownership)"
    raise Forbidden(
        f"{what} belongs to {whose}; renaming or deleting another key's data needs an admin key "
        f"(the request's key is {key_name!r})"
    )


def record_write(
    *, session: Session, key_name: str | None, method: str, path: str, status_code: int,
    location: str | None = None, client: str | None = None,
) -> None:
    """Append one write request to the audit log."""
    session.add(AuditEntry(
        key_name=key_name, method=method[:8], path=path[:500], status_code=int(status_code),
        location=None if location is None else location[:500],
        client=None if client is None else client[:100],
    ))


def list_audit(*, session: Session, key_name: str | None = None, limit: int = 100) -> list[AuditEntry]:
    """The latest audit entries, newest first (of one key's name if given)."""
    q = select(AuditEntry).order_by(AuditEntry.id.desc()).limit(limit)
    if key_name is not None:
        q = q.where(AuditEntry.key_name == key_name)
    return list(session.scalars(q))
