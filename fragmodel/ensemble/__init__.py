"""Monte Carlo ensembles of fragment trajectories and the report's section-5 study.

Public API (the catalogue service calls these with index ranges from its job rows):

* :class:`EnsembleSpec` (canonical ``to_dict`` / ``from_dict``), :class:`Distribution`;
* :func:`sample_members` ``(spec, indices) -> (initial_states (k, 13), scale (k,))``;
* :func:`run_members` ``(spec, indices, workers=None, progress=None) -> MemberResults``;
* statistics (:mod:`fragmodel.ensemble.stats`): :func:`quantile_block`, :func:`bootstrap_quantiles`,
  :func:`drift_statistics`, :func:`histogram`, :func:`summarize`;
* tumbling (:mod:`fragmodel.ensemble.tumbling`): :func:`classify_tumbling`, :func:`tumbling_fractions`;
* the study (:mod:`fragmodel.ensemble.study`): :func:`load_study`, :func:`run_study`.

Member ``i`` draws from ``np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,)))``.
"""

from fragmodel.ensemble.distributions import Distribution
from fragmodel.ensemble.results import MemberResults
from fragmodel.ensemble.run import run_members
from fragmodel.ensemble.spec import EnsembleSpec, member_rng, sample_members
from fragmodel.ensemble.stats import (
    QUANTILE_KEYS,
    bootstrap_quantiles,
    drift_statistics,
    histogram,
    quantile_block,
)
from fragmodel.ensemble.summary import summarize
from fragmodel.ensemble.tumbling import TumblingOptions, classify_tumbling, tumbling_fractions

__all__ = [
    "Distribution",
    "EnsembleSpec",
    "MemberResults",
    "QUANTILE_KEYS",
    "TumblingOptions",
    "bootstrap_quantiles",
    "classify_tumbling",
    "drift_statistics",
    "histogram",
    "member_rng",
    "quantile_block",
    "run_members",
    "sample_members",
    "summarize",
    "tumbling_fractions",
]
