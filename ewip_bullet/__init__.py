"""ewip-bullet: the Extendable Wheeled Inverted Pendulum in PyBullet.

Data flows one way: :class:`EWIPParams` → URDF → :class:`EWIPSim` (checked against
:mod:`ewip_bullet.robots.ewip.model`) → Gymnasium env → controllers → evaluation.
"""

from .robots.ewip import ACTION_NAMES, STATE_NAMES, EWIPParams, EWIPSim
from .runner import EpisodeLog, run_episode
from .trajectory import PAPER_TRAJECTORY, Trajectory

__all__ = ["EWIPParams", "EWIPSim", "STATE_NAMES", "ACTION_NAMES", "Trajectory", "PAPER_TRAJECTORY",
           "run_episode", "EpisodeLog"]
__version__ = "0.1.0"

# Gymnasium environments: importing registers EWIP-v0 and EWIP-EH-v0.
from .envs import ENV_IDS, EWIPEnv  # noqa: E402

__all__ += ["EWIPEnv", "ENV_IDS"]
