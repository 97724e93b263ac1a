"""The study figures of an ensemble's members (``fragmodel.plots.ensemble``) as PNG bytes."""

from __future__ import annotations

import io

from sqlalchemy.orm import Session

from services.catalog.blobs.store import BlobStore
from services.catalog.ensembles.members import (
    history,
    list_members,
    member_conditions,
    stations_of,
    stored_results,
)
from services.catalog.ensembles.models import Ensemble
from services.catalog.errors import Conflict, NotAvailable, NotFound

FIGURES = (
    "distance_histogram",
    "angular_speed_histogram",
    "drift_boxplots",
    "trajectories",
    "velocity_distance",
)


def figure_title(*, session: Session, ensemble: Ensemble, members: int) -> str:
    """``"<fragment name>, ensemble 9 (30 members)"``: the fragment's name first (the figures said
    only "ensemble 9"), its ``$`` escaped so that matplotlib draws it as text, not math markup."""
    from services.catalog.fragments.models import Fragment

    fragment = session.get(Fragment, ensemble.fragment_id)
    name = fragment.name if fragment is not None and fragment.name else f"fragment {ensemble.fragment_id}"
    name = name.replace("\n", " ").replace("$", r"\$")
    return f"{name}, ensemble {ensemble.id} ({members} members)"


def figure_png(*, session: Session, blobs: BlobStore, ensemble: Ensemble, name: str) -> bytes:
    """A study figure of the ensemble's members (``fragmodel.plots.ensemble``) as PNG bytes."""
    if name not in FIGURES:
        raise NotFound(f"no figure named {name!r}; available: {', '.join(FIGURES)}")
    results = stored_results(
        session=session, ensemble=ensemble, conditions=member_conditions(ensemble_id=ensemble.id)
    )
    if not len(results):
        raise Conflict(f"ensemble {ensemble.id} has no members yet ({ensemble.status})")
    # Imported when a figure is asked for, not with the module: fragmodel.plots loads matplotlib
    # (~1.4 s measured, and tens of MB), which no other request and no job of the API or worker needs.
    try:
        from fragmodel.plots import ensemble as plots
    except ImportError as exc:  # pragma: no cover - plots are part of the package
        raise NotAvailable(f"figures are not available: {exc}") from None
    title = figure_title(session=session, ensemble=ensemble, members=len(results))
    png = io.BytesIO()  # drawn in memory: the plots write to a binary file-like object
    try:
        if name == "distance_histogram":
            plots.plot_distance_histogram(
                png,
                results["distance_m"],
                quantiles=(ensemble.summary or {}).get("distance_m"),
                title=title,
            )
        elif name == "angular_speed_histogram":
            plots.plot_angular_speed_histogram(png, results["final_angular_speed_rad_s"], title=title)
        elif name == "drift_boxplots":
            if not stations_of(ensemble):
                raise Conflict("this ensemble has no drift stations (output.drift_stations_m)")
            plots.plot_drift_boxplots(png, results["station_drift_m"], results.stations_m, title=title)
        else:
            first, _ = list_members(
                session=session, conditions=member_conditions(ensemble_id=ensemble.id), limit=200
            )  # the first 200 members by index, as before
            hist = [history(blobs=blobs, member=r) for r in first if r.history_sha256]
            if not hist:
                raise Conflict(
                    f"the {name} figure needs member histories; run the ensemble with "
                    "output.history_every > 0"
                )
            if name == "trajectories":
                plots.plot_trajectories(png, [h["position_m"] for h in hist], title=title)
            else:
                plots.plot_velocity_distance(
                    png,
                    [h["position_m"][:, 0] for h in hist],
                    [h["velocity_m_s"][:, 0] for h in hist],
                    title=title,
                )
    except ValueError as exc:  # data the figure cannot show (e.g. no member reached a station)
        raise Conflict(f"cannot draw {name} for ensemble {ensemble.id}: {exc}") from None
    return png.getvalue()
