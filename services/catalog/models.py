"""Every ORM model of the catalogue, imported in one place (Alembic's target metadata)."""

from services.catalog.aero.models import AeroDatabase
from services.catalog.auth.models import ApiKey
from services.catalog.blobs.models import Blob
from services.catalog.db import Base
from services.catalog.ensembles.models import Ensemble, TrajectoryMember
from services.catalog.fragments.models import Fragment, FragmentTag
from services.catalog.hazard.models import HazardBatch, HazardStudy
from services.catalog.jobs.models import Job

__all__ = [
    "Base",
    "AeroDatabase",
    "ApiKey",
    "Blob",
    "Ensemble",
    "Fragment",
    "FragmentTag",
    "HazardBatch",
    "HazardStudy",
    "Job",
    "TrajectoryMember",
]
