"""Results pages a person looks at: one HTML file per evaluation, statistics run and tune.

Each page opens from its folder in any browser, with no server and nothing fetched from outside:
style and script are inline, figures and videos are files beside it (or inlined when elsewhere).

* :func:`write_eval_page` — ``ewip eval``'s ``index.html``: metrics, videos in step, figures, configuration;
* :func:`write_stats_page` — ``ewip stats --page``: the IQM/CI figure, the table, P(improvement);
* :func:`write_tune_page` — ``ewip tune``'s ``index.html``: the best result against trials, the winning settings.
"""

from .eval_page import write_eval_page
from .stats_page import write_stats_page
from .tune_page import write_tune_page

__all__ = ["write_eval_page", "write_stats_page", "write_tune_page"]
