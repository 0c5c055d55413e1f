"""The planar E-WIP of the paper: one wheel, a link whose length a prismatic joint changes, and a bob.

* :mod:`.params`: :class:`EWIPParams`, every physical parameter and limit (the one source of truth);
* :mod:`.urdf`: the URDF generator (``urdf/ewip.urdf``, ``ewip urdf``);
* :mod:`.sim`: :class:`EWIPSim`, the robot in PyBullet, and the state's conventions;
* :mod:`.mujoco_sim`: :class:`MuJoCoSim`, the same URDF in MuJoCo behind the same interface;
* :mod:`.model`: the symbolic Lagrangian model, its linearisation and numpy code;
* :mod:`.analytic`: :class:`AnalyticSim`, the model as a batched simulation (numpy; JAX through the same code);
* :mod:`.agreement`: the engines against the model (``ewip validate``).
"""

from .params import EWIPParams
from .sim import ACTION_NAMES, STATE_NAMES, EWIPSim

__all__ = ["EWIPParams", "EWIPSim", "STATE_NAMES", "ACTION_NAMES"]
