"""The two-wheeled extendable robot (EWIP2): two planar E-WIPs side by side, one body, in 3D.

* :mod:`.params`: :class:`EWIP2Params`, derived from the planar :class:`~ewip_bullet.robots.ewip.params.EWIPParams`
  (each side's wheel, link and limits) plus the track width;
* :mod:`.urdf`: the URDF generator (``urdf/ewip2.urdf``, ``ewip urdf --robot ewip2``);
* :mod:`.sim`: :class:`EWIP2Sim`, the robot on a floating base in PyBullet, and the state's conventions;
* :mod:`.mujoco_sim`: :class:`~.mujoco_sim.EWIP2MuJoCoSim`, the same URDF and interface in MuJoCo (imported on
  demand: it imports mujoco);
* :mod:`.model`: the analytic model by Kane's method (imported on demand: deriving it takes seconds), its
  linearisation about upright at any height and its numpy and JAX code;
* :mod:`.agreement`: the model against PyBullet and MuJoCo in four classes of motion (``ewip validate --robot ewip2``);
* :mod:`.commands`: velocity commands (v, ω, h), command sources, :func:`~.commands.command_suite`;
* :mod:`.control`: the LQR and the CVXPY MPC following them on the 3D linearization (imported on demand: they
  derive the model; the MPC imports CVXPY);
* :mod:`.path`: pure pursuit over x–y waypoints (a figure eight), a command source;
* :mod:`.closed_loop`: a controller driving the robot in PyBullet, and the run's tracking metrics.
"""

from .params import EWIP2Params
from .sim import ACTION_NAMES, STATE_DIM, STATE_NAMES, EWIP2Sim, rest_state
from .urdf import build_urdf, write_urdf

__all__ = ["EWIP2Params", "EWIP2Sim", "STATE_NAMES", "STATE_DIM", "ACTION_NAMES", "rest_state", "build_urdf",
           "write_urdf"]
