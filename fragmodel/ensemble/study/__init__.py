"""The report's study (section 5) as one reproducible run: ``fragmodel study CONFIG.toml --out DIR``.

* :mod:`.config`: the study file (:func:`load_study`, :func:`parse_study`, :class:`StudyConfig`);
* :mod:`.cases`: flying the cases (reuse, one batch per set of cases, history decimation);
* :mod:`.policy`: when a batch uses all cores (:class:`ParallelPolicy`, :data:`POLICY`);
* :mod:`.summary`: the summary blocks (orientation, spin, size, convergence, bootstrap);
* :mod:`.run`: :func:`run_study`, which writes summary.json, the members table, the figures
  and the page (those two from :mod:`fragmodel.report`).
"""

from fragmodel.ensemble.study.cases import _fly, _history_every
from fragmodel.ensemble.study.config import FLY_SECTIONS, StudyConfig, load_study, parse_study
from fragmodel.ensemble.study.policy import POLICY, ParallelPolicy, cores
from fragmodel.ensemble.study.run import SUMMARY_KEYS, run_study

__all__ = [
    "FLY_SECTIONS",
    "POLICY",
    "ParallelPolicy",
    "SUMMARY_KEYS",
    "StudyConfig",
    "cores",
    "load_study",
    "parse_study",
    "run_study",
    "_fly",
    "_history_every",
]
