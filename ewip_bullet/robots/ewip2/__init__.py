"""The two-wheeled extendable robot (EWIP2): two planar E-WIPs side by side, one body, in 3D.

* :mod:`.params`: :class:`EWIP2Params`, derived from the planar :class:`~ewip_bullet.params.EWIPParams`
  (each side's wheel, link and limits) plus the track width;
* :mod:`.urdf`: the URDF generator (``urdf/ewip2.urdf``, ``ewip urdf --robot ewip2``);
* :mod:`.sim`: :class:`EWIP2Sim`, the robot on a floating base in PyBullet, and the state's conventions;
* :mod:`.model`: the analytic model by Kane's method (imported on demand: deriving it takes seconds), its
  linearisation about upright at any height and its numpy and JAX code;
* :mod:`.validation`: the model against PyBullet in four classes of motion (``ewip validate --robot ewip2``).
"""

from .params import EWIP2Params
from .sim import ACTION_NAMES, STATE_DIM, STATE_NAMES, EWIP2Sim, rest_state
from .urdf import build_urdf, write_urdf

__all__ = ["EWIP2Params", "EWIP2Sim", "STATE_NAMES", "STATE_DIM", "ACTION_NAMES", "rest_state", "build_urdf",
           "write_urdf"]
