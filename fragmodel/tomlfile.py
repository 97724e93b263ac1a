"""Reading a configuration file's TOML document, with one clear error naming the file."""

from __future__ import annotations

import tomllib
from pathlib import Path

__all__ = ["read_toml_file"]


def read_toml_file(path, what: str) -> dict:
    """The document of the TOML file ``path``, or one error naming the file: missing
    (FileNotFoundError), a directory (IsADirectoryError), not UTF-8 text or not valid TOML
    (ValueError). ``what`` names the kind of file in the messages ("study", "hazard study")."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such {what} file")
    if path.is_dir():
        raise IsADirectoryError(f"{path}: is a directory, expected a {what} TOML file")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a text (UTF-8) file") from None
