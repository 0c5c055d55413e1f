"""Results over seeds: IQM with stratified-bootstrap confidence intervals, and probability of improvement.

Two steps, so that the numbers can be regenerated from small committed files:

1. :func:`evaluate_study` runs every trained run of a study (``ewip study`` output) in PyBullet
   from several evaluation starts (and, for the tracking protocol, on held-out references) and
   writes one row per run × episode (``episodes.csv``). This needs the run folders.
2. :func:`statistics_table` reads such episode tables and aggregates each metric with rliable:
   the interquartile mean over seeds × evaluation episodes, its 95 % stratified bootstrap CI,
   and :func:`probability_of_improvement` between variants. ``ewip stats`` does both.

Scores are rliable's (runs × tasks) matrix per variant (:func:`score_matrix`). The table's ``iqm``
column is the interquartile mean, except for ``success_rate``, whose aggregate is the mean (the
rate itself). Lower is better for every metric except ``success_rate``.

=============  ==========================================================================
module         job
=============  ==========================================================================
``aggregate``  score matrices, IQM / mean with stratified-bootstrap CIs, P(improvement) (a table of
               each variant against base variants)
``tables``     episode tables: their columns, reading them checked as data, atomic writes
``figures``    the statistics figure: IQM with its 95 % CI per variant and metric
``seeds``      a variant's seeds ranked, its median seed, and shipping that seed's policy
``targets``    the tracking protocol's targets for a shipped policy
``evaluate``   trained runs and baselines evaluated into episode rows (cached per run)
=============  ==========================================================================
"""

from .aggregate import (
    AGGREGATE,
    HIGHER_IS_BETTER,
    IMPROVEMENT_FIELDS,
    METRICS,
    STAT_FIELDS,
    improvement_table,
    interval_estimate,
    probability_of_improvement,
    score_matrix,
    statistics_table,
)
from .episodes import (
    EVALUATION_VERSION,
    EvalPlan,
    evaluate_controllers,
    evaluate_policy,
    evaluate_study,
    held_out_references,
)
from .figures import plot_statistics
from .seeds import median_seed, ranking_evaluation, seed_ranking, ship_median_seed
from .tables import (
    EPISODE_FIELDS,
    HELD_OUT_EVALUATION,
    OPTIONAL_FIELDS,
    PAPER_EVALUATION,
    read_episodes,
    write_table,
)
from .targets import TARGET_FIELDS, TRACKING_TARGETS, tracking_targets

__all__ = [
    "AGGREGATE", "EPISODE_FIELDS", "EVALUATION_VERSION", "EvalPlan", "HELD_OUT_EVALUATION",
    "HIGHER_IS_BETTER", "IMPROVEMENT_FIELDS", "METRICS", "OPTIONAL_FIELDS", "PAPER_EVALUATION", "STAT_FIELDS", "TARGET_FIELDS",
    "TRACKING_TARGETS", "evaluate_controllers", "evaluate_policy", "evaluate_study", "held_out_references",
    "improvement_table", "interval_estimate", "median_seed", "plot_statistics", "probability_of_improvement",
    "ranking_evaluation", "read_episodes", "score_matrix", "seed_ranking", "ship_median_seed",
    "statistics_table", "tracking_targets", "write_table",
]
