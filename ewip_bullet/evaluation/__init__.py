"""The paper's comparison: every controller on one trajectory, as numbers, figures and videos.

=================  ======================================================================
module             job
=================  ======================================================================
``config``         the YAML (``eval/paper.yaml``), checked key by key; builds the controllers
``metrics``        one episode's row of the table; :func:`compare` runs them from one start
``figures``        Figs. 7–11 and the torque-map similarity
``robustness``     the disturbance scenarios over seeds, through the training wrappers
=================  ======================================================================
"""

from .config import (
                     CONTROLLER_KINDS,
                     ControllerSpec,
                     EvalConfig,
                     HeatmapSpec,
                     VideoSpec,
                     build_controllers,
                     load_eval_config,
)
from .figures import (
                     heatmap_lineup,
                     map_similarity,
                     plot_paper_figures,
                     torque_grid,
                     torque_heatmaps,
                     write_similarity,
)
from .metrics import METRIC_COLUMNS, compare, metrics, write_metrics
from .robustness import (
                     RobustnessSpec,
                     Scenario,
                     robustness,
                     scenario,
                     scenario_wrappers,
                     write_robustness,
)

__all__ = ["CONTROLLER_KINDS", "ControllerSpec", "EvalConfig", "HeatmapSpec", "RobustnessSpec", "VideoSpec",
           "build_controllers", "load_eval_config", "heatmap_lineup", "map_similarity", "plot_paper_figures", "torque_grid",
           "torque_heatmaps", "write_similarity", "METRIC_COLUMNS", "compare", "metrics", "write_metrics", "Scenario", "robustness",
           "scenario", "scenario_wrappers", "write_robustness"]
