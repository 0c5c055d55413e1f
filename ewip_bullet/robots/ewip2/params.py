"""Parameters of the two-wheeled extendable robot (EWIP2), derived from the planar robot's.

Each side of the robot is the planar E-WIP of :class:`~ewip_bullet.robots.ewip.params.EWIPParams`: its wheel, its link
(the rod), its travel and its actuator limits. The body carries the two bobs: their mass, and as its pitch
inertia their two pitch inertias, so that with equal legs and equal inputs the robot is two planar E-WIPs
side by side. Only what the planar robot lacks is new here: the track width. Every other number is read
from the one :class:`EWIPParams`, never copied.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from ... import schema
from ..ewip.params import EWIPParams


@dataclass(frozen=True)
class EWIP2Params:
    """The two-wheeled robot: two planar sides ``side`` at ``±track_width / 2`` from the body's centre.

    SI units throughout. The derived properties below are the body's; the legs and wheels are
    ``side``'s rod and wheel.
    """

    side: EWIPParams = field(default_factory=EWIPParams)
    """Each side's wheel, link, travel and limits (tau_max, f_in_max), and the ground's friction and gravity."""
    track_width: float = 0.30
    """Distance between the two wheels' mid-planes [m], the two legs' axes and the two bobs' centres."""

    def __post_init__(self) -> None:
        if not isinstance(self.side, EWIPParams):
            raise TypeError(f"EWIP2Params.side must be an EWIPParams, got {type(self.side).__name__}")
        schema.number(self.track_width, "EWIP2Params.track_width", lo=0.0, lo_open=True)
        # The two bobs (one body) and the two wheels must not overlap.
        clearance = max(2 * self.side.bob_radius, self.side.wheel_width)
        if self.track_width <= clearance:
            raise ValueError(
                f"EWIP2Params.track_width must exceed {clearance!r} m (two bob radii or a wheel width, so the "
                f"sides do not overlap), got {self.track_width!r}"
            )

    # The body: the two bobs as point-symmetric spheres at (0, ±track_width/2, 0) of its frame.
    @property
    def body_mass(self) -> float:
        """Mass of the body [kg]: the two bobs'."""
        return 2.0 * self.side.bob_mass

    @property
    def body_pitch_inertia(self) -> float:
        """Body moment of inertia about its pitch axis (y) through its centre [kg·m²]: the two bobs' own."""
        return 2.0 * self.side.bob_inertia

    @property
    def body_roll_inertia(self) -> float:
        """Body moment of inertia about its roll axis (x) [kg·m²]: two spheres at ±track/2 (parallel axes)."""
        return 2.0 * (self.side.bob_inertia + self.side.bob_mass * (self.track_width / 2) ** 2)

    @property
    def body_yaw_inertia(self) -> float:
        """Body moment of inertia about its yaw axis (z) [kg·m²]: the same two spheres as the roll axis."""
        return self.body_roll_inertia

    # Each side's minor moments, which the planar robot never needs (it neither yaws nor rolls).
    @property
    def wheel_diametral_inertia(self) -> float:
        """Wheel moment of inertia about a diameter [kg·m²]: a solid disc of the wheel's width, m (3R² + w²)/12."""
        p = self.side
        return p.wheel_mass * (3 * p.wheel_radius**2 + p.wheel_width**2) / 12.0

    @property
    def rod_axial_inertia(self) -> float:
        """Leg (rod) moment of inertia about its own axis [kg·m²]: a solid cylinder, m r²/2."""
        return self.side.rod_mass * self.side.rod_radius**2 / 2.0

    @property
    def total_mass(self) -> float:
        """Mass of the whole robot [kg]: two planar robots'."""
        return 2.0 * self.side.total_mass

    def replace(self, **changes) -> "EWIP2Params":
        """A copy with some fields changed (validated like a new instance)."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(f"EWIP2Params has no field(s) {sorted(unknown)}")
        return dataclasses.replace(self, **changes)
