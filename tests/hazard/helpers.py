"""What the catalogue's hazard tests compare against: ``fragmodel hazard``'s hazard.json for a
description, and the keys of hazard.json that differ between two runs of one description."""

from __future__ import annotations

import copy
import json
from pathlib import Path

from fragmodel.hazard.config import parse_hazard
from fragmodel.hazard.output import write_hazard_outputs
from fragmodel.hazard.run import run_hazard

#: the wall times, the TOML file's name (none through the API) and the list of files written
RUN_KEYS = ("timing_s", "study_file", "outputs")


def comparable(summary: dict) -> dict:
    """hazard.json without :data:`RUN_KEYS`."""
    return {k: v for k, v in summary.items() if k not in RUN_KEYS}


def library_json(tree: dict, out: Path, workers: int = 1) -> dict:
    """hazard.json as ``fragmodel hazard`` writes it for ``tree`` (figures not drawn)."""
    result = run_hazard(parse_hazard(copy.deepcopy(tree)), progress=False, workers=workers)
    files = write_hazard_outputs(result, out, figures=False, report=False)
    return json.loads(files["json"].read_text(encoding="utf-8"))
