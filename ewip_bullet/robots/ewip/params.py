"""Physical parameters of the E-WIP: the one source of truth.

Every length is in metres, mass in kilograms, time in seconds, angle in radians,
torque in N·m and force in N. The URDF in ``urdf/`` is generated from
:class:`EWIPParams`, and both the PyBullet simulation and the analytic model read
their numbers from it, never from each other.

The defaults are the paper's Table 1 (friction, wheel radius and mass, link length
range, bob radius and mass). Values the paper leaves out are chosen here and their
reasons given field by field.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ... import schema


@dataclass(frozen=True)
class EWIPParams:
    """Parameters of the Extendable Wheeled Inverted Pendulum (SI units).

    The robot: a wheel of radius ``wheel_radius``; on its axle a revolute joint
    (pitch ``theta``) carries a straight rod of length ``rod_length``; the bob, a
    sphere, slides along the rod on a prismatic joint whose position ``l`` is the
    distance from the wheel centre to the bob centre.
    """

    # --- Table 1 of the paper -------------------------------------------------
    ground_friction: float = 0.6
    """Coulomb friction coefficient between wheel and ground (Table 1)."""
    wheel_radius: float = 0.100
    """Wheel radius R_w [m] (Table 1)."""
    wheel_mass: float = 0.25
    """Wheel mass m_w [kg] (Table 1)."""
    link_length_min: float = 0.25
    """Lower limit of the link length l [m] (Table 1)."""
    link_length_max: float = 0.50
    """Upper limit of the link length l [m] (Table 1)."""
    bob_radius: float = 0.050
    """Bob radius [m] (Table 1)."""
    bob_mass: float = 0.125
    """Bob mass m_p [kg] (Table 1)."""

    # --- Not in the paper: chosen here ----------------------------------------
    gravity: float = 9.81
    """Gravitational acceleration g [m/s²], standard value; the paper gives none."""
    wheel_width: float = 0.03
    """Wheel thickness [m]; only the visual shape and the two minor moments of
    inertia use it (the planar model needs only the axial moment)."""
    rod_mass: float = 0.05
    """Mass of the rod that guides the bob [kg]. The paper's Lagrangian (eq. 1)
    has no rod; a real prismatic guide has mass, so the model includes it. Set a
    small value (it must stay positive) to approach the paper's massless link."""
    rod_length: float = 0.50
    """Rod length [m], from the wheel centre up: equal to the maximum link length
    so that the bob's whole travel lies on the rod."""
    rod_radius: float = 0.008
    """Rod radius [m]; visual and the rod's minor inertia only."""
    link_length_nominal: float = 0.375
    """Link length [m] of the upright rest the controllers linearise about:
    the middle of the travel, so that the link can extend as far as retract."""
    tau_max: float = 0.5
    """Wheel-motor torque limit |tau| [N·m]. Commands beyond it are clipped. A
    little above the 0.42 N·m at which the wheel of the robot standing upright
    at rest starts to slip (docs/model.md): more would mostly spin the wheel."""
    f_in_max: float = 5.0
    """Link-actuator force limit |F_in| [N]. Commands beyond it are clipped; four
    times the bob's weight, so the link can hold the bob and still accelerate it."""

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            schema.number(value, f"EWIPParams.{field.name}")
        positive = (
            "wheel_radius", "wheel_mass", "wheel_width", "bob_radius", "bob_mass", "rod_mass",
            "rod_length", "rod_radius", "link_length_min", "link_length_max",
            "link_length_nominal", "gravity", "tau_max", "f_in_max",
        )
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f"EWIPParams.{name} must be positive, got {getattr(self, name)!r}")
        if self.ground_friction < 0:
            raise ValueError(f"EWIPParams.ground_friction must be non-negative, got {self.ground_friction!r}")
        if not self.link_length_min < self.link_length_max:
            raise ValueError(
                "EWIPParams.link_length_min must be below link_length_max, got "
                f"{self.link_length_min!r} >= {self.link_length_max!r}"
            )
        if not self.link_length_min <= self.link_length_nominal <= self.link_length_max:
            raise ValueError(
                "EWIPParams.link_length_nominal must lie in [link_length_min, link_length_max], "
                f"got {self.link_length_nominal!r}"
            )
        if self.link_length_max > self.rod_length + 1e-12:
            raise ValueError(
                f"EWIPParams.rod_length ({self.rod_length!r}) must be at least link_length_max "
                f"({self.link_length_max!r}) so the bob stays on the rod"
            )

    # Derived quantities: functions of the fields above, never stored twice.
    @property
    def wheel_inertia(self) -> float:
        """Wheel moment of inertia about its axle [kg·m²]: a solid disc, m R²/2."""
        return 0.5 * self.wheel_mass * self.wheel_radius**2

    @property
    def bob_inertia(self) -> float:
        """Bob moment of inertia about its centre [kg·m²]: a solid sphere, 2 m r²/5."""
        return 0.4 * self.bob_mass * self.bob_radius**2

    @property
    def rod_inertia(self) -> float:
        """Rod moment of inertia about its centre, pitch axis [kg·m²]: m L²/12."""
        return self.rod_mass * self.rod_length**2 / 12.0

    @property
    def total_mass(self) -> float:
        """Mass of the whole robot [kg]."""
        return self.wheel_mass + self.rod_mass + self.bob_mass

    def replace(self, **changes: float) -> "EWIPParams":
        """A copy with some fields changed (validated like a new instance)."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(f"EWIPParams has no field(s) {sorted(unknown)}")
        return dataclasses.replace(self, **changes)
