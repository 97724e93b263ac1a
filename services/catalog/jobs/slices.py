"""Long flights in slices, so that deleting their parent stops them within about a second.

A batch job flies its members in slices of about :data:`CANCEL_CHECK_S` seconds (sized from the
slices already flown) and checks between two slices that its job row is still its own
(:meth:`JobContext.check_still_owned`: the row of a deleted ensemble's or hazard study's job is
gone, and :class:`~services.catalog.jobs.context.JobCancelled` ends the batch quietly). A
member's result does not depend on the slicing (its own seed, its own integration), so the
members are those of one call.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from services.catalog.jobs.context import JobContext

#: seconds of flight between two checks that the batch's job still exists (a deleted parent
#: stops its running batches within about this long, plus one slice)
CANCEL_CHECK_S = 1.0
#: fewest and most members flown between two checks (two lane groups of the kernel; the most
#: is a multiple of the kernel's 256-member calls, so large slices fly exactly as one call did)
SLICE_MIN_MEMBERS = 64
SLICE_MAX_MEMBERS = 4096


def fly_in_slices(
    ctx: JobContext, fly: Callable[[np.ndarray], Any], indices: np.ndarray, concat: Callable[[list], Any]
) -> Any:
    """``fly(chunk)`` over ``indices`` in slices, ``ctx.check_still_owned()`` between two of them;
    returns ``concat(parts)`` (or the one part)."""
    parts = []
    pos, size = 0, SLICE_MIN_MEMBERS
    while True:
        chunk = indices[pos : pos + size]
        t = time.perf_counter()
        parts.append(fly(chunk))
        per_member = (time.perf_counter() - t) / max(1, len(chunk))
        pos += len(chunk)
        if pos >= len(indices):
            break
        ctx.check_still_owned()
        size = int(CANCEL_CHECK_S / max(per_member, 1e-9))
        size = max(SLICE_MIN_MEMBERS, min(SLICE_MAX_MEMBERS, size // SLICE_MIN_MEMBERS * SLICE_MIN_MEMBERS))
    return parts[0] if len(parts) == 1 else concat(parts)
