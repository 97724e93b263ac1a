"""Text that goes into files other programs open: CSV cells a spreadsheet would run as formulas.

A text cell starting with ``=``, ``+``, ``-``, ``@``, a tab or a carriage return is a formula to
Excel, LibreOffice and Google Sheets (CSV injection): a fragment named ``=HYPERLINK(...)`` runs
when an analyst opens the members CSV. :func:`csv_cell` prefixes such a text with a single quote
(OWASP's rule); numbers are never changed (``-3.5`` stays a number). One rule for every CSV the
project writes: the library's members CSV, the catalogue's exports, ``fragcat query`` and
``fragcat fetch``.
"""

from __future__ import annotations

__all__ = ["FORMULA_PREFIXES", "csv_cell"]

#: A text cell starting with one of these is a formula to a spreadsheet (OWASP, CSV injection).
FORMULA_PREFIXES = ("=", "+", "-", "@", "\t", "\r")


def csv_cell(v):
    """A value as a CSV cell: None empty, a text that a spreadsheet would run as a formula
    prefixed with a single quote (OWASP's rule), anything else unchanged."""
    if v is None:
        return ""
    if isinstance(v, str) and v.startswith(FORMULA_PREFIXES):
        return "'" + v
    return v
