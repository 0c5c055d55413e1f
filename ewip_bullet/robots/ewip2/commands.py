"""Velocity commands for the two-wheeled robot: forward speed v, yaw rate ω and body height h.

A command is what a joystick gives (upkie's base-velocity interface, with the height added):

* ``v`` [m/s]: the forward speed of the wheel centres' midpoint along the heading ψ (> 0 forward);
* ``omega`` [rad/s]: the yaw rate ψ̇ (> 0 counter-clockwise seen from above, turning left);
* ``h`` [m]: the body height, the mean leg length ``(l_l + l_r) / 2``: the body centre's height above the wheel
  axle when upright (the ``height`` of :func:`.model.linearize`). The body is kept level: roll → 0.

A command source is any callable ``source(t, state) -> Command`` of the time [s] and the 20-state of :mod:`.sim`
(a time schedule ignores the state; the path follower of :mod:`.path` does not). :class:`CommandSchedule` is the
piecewise-linear one, from knots: holds, steps (two knots at one time) and ramps; :func:`command_suite` gives the
families the evaluation runs (holds, steps, ramps, turns in place, S-curves, height changes and all combined).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, NamedTuple, Sequence

import numpy as np

from .params import EWIP2Params

__all__ = ["Command", "CommandLimits", "CommandSchedule", "CommandSource", "CommandFamily", "command_suite",
           "check_command"]

COMMAND_NAMES = ("v", "omega", "h")


class Command(NamedTuple):
    """A velocity command: forward speed ``v`` [m/s], yaw rate ``omega`` [rad/s], body height ``h`` [m]."""

    v: float
    omega: float
    h: float


#: A command source: ``source(t [s], state (20,)) -> Command``.
CommandSource = Callable[[float, np.ndarray], Command]


@dataclass(frozen=True)
class CommandLimits:
    """The commands the controllers accept (SI units).

    ``v_max`` and ``omega_max`` are what the 0.5 N·m wheels reach without slipping in a few seconds from rest;
    the height keeps ``height_margin`` inside the legs' travel, so that a leg can still move both ways to keep the
    body level and balance.
    """

    v_max: float = 1.0
    """Largest |v| [m/s]."""
    omega_max: float = 2.0
    """Largest |ω| [rad/s]."""
    height_margin: float = 0.03
    """Margin [m] of the commanded height inside the legs' travel [link_length_min, link_length_max]."""

    def height_range(self, params: EWIP2Params) -> tuple[float, float]:
        """The commanded heights allowed for ``params`` [m]."""
        return (params.side.link_length_min + self.height_margin, params.side.link_length_max - self.height_margin)


def check_command(command: Sequence[float], params: EWIP2Params = EWIP2Params(),
                  limits: CommandLimits = CommandLimits()) -> Command:
    """``command`` as a :class:`Command`, or a ``ValueError`` naming the entry that is not finite or out of range."""
    values = np.asarray(command, dtype=float)
    if values.shape != (3,):
        raise ValueError(f"command must be (v, omega, h), three numbers, got shape {values.shape}")
    for name, value in zip(COMMAND_NAMES, values.tolist()):
        if not math.isfinite(value):
            raise ValueError(f"command {name}={value!r} is not finite")
    v, omega, h = (float(x) for x in values)
    lo, hi = limits.height_range(params)
    if abs(v) > limits.v_max:
        raise ValueError(f"command v={v!r} m/s is outside [-{limits.v_max:g}, {limits.v_max:g}]")
    if abs(omega) > limits.omega_max:
        raise ValueError(f"command omega={omega!r} rad/s is outside [-{limits.omega_max:g}, {limits.omega_max:g}]")
    if not lo - 1e-9 <= h <= hi + 1e-9:  # (rounding: a ramp's interpolated end)
        raise ValueError(f"command h={h!r} m is outside [{lo:g}, {hi:g}] (the legs' travel less a margin)")
    return Command(v, omega, h)


class CommandSchedule:
    """A piecewise-linear command in time, through knots ``(t, v, omega, h)``.

    Between knots each entry is interpolated linearly (a ramp; equal values: a hold); two knots at one time make a
    step there (the later knot holds from it on). Before the first knot the first holds, after the last the last.

    Args:
        knots: rows ``(t [s], v [m/s], omega [rad/s], h [m])``, times non-decreasing, at most two at one time.
        name: a label for tables and figures.
    """

    def __init__(self, knots: Sequence[Sequence[float]], name: str = "schedule") -> None:
        k = np.asarray(knots, dtype=float)
        if k.ndim != 2 or k.shape[1] != 4 or len(k) < 1:
            raise ValueError(f"knots must be rows (t, v, omega, h), got shape {k.shape}")
        if not np.all(np.isfinite(k)):
            raise ValueError("knots must be finite")
        dt = np.diff(k[:, 0])
        if np.any(dt < 0):
            raise ValueError("knot times must be non-decreasing")
        if np.any((dt[:-1] == 0) & (dt[1:] == 0)):
            raise ValueError("at most two knots may share a time (a step)")
        self.knots, self.name = k, str(name)

    @property
    def duration(self) -> float:
        """The last knot's time [s]."""
        return float(self.knots[-1, 0])

    def __call__(self, t: float, state: np.ndarray | None = None) -> Command:
        times = self.knots[:, 0]
        i = int(np.searchsorted(times, t, side="right"))  # knots[i - 1] is the last at or before t
        if i == 0:
            return Command(*self.knots[0, 1:])
        if i == len(times):
            return Command(*self.knots[-1, 1:])
        (t0, *a), (t1, *b) = self.knots[i - 1], self.knots[i]
        w = (t - t0) / (t1 - t0)  # t1 > t0: a shared time is never straddled with side="right"
        return Command(*((1 - w) * np.array(a) + w * np.array(b)))

    def __repr__(self) -> str:
        return f"CommandSchedule({self.name!r}, {len(self.knots)} knots, {self.duration:g} s)"


def command_suite(params: EWIP2Params = EWIP2Params()) -> dict[str, CommandSchedule]:
    """The command families the controllers are judged on, each from rest at the nominal height, 8 s.

    * ``hold``: standing still (v = ω = 0) at the nominal height;
    * ``steps``: forward speed steps 0 → 0.2 → 0 → −0.2 → 0 m/s, as a joystick pushed and released;
    * ``ramps``: forward speed ramps up to 0.6 m/s and back down to −0.3 m/s;
    * ``turn_in_place``: yaw rate steps 0 → 1 → 0 → −1 → 0 rad/s at v = 0 (a left turn, a stop, a right turn);
    * ``s_curve``: driving at 0.3 m/s while the yaw rate ramps between +0.8 and −0.8 rad/s (left, then right);
    * ``height``: the body raised and lowered through most of the legs' travel at 0.1 m/s, standing still;
    * ``combined``: speed, yaw rate and height changing together.
    """
    h0 = params.side.link_length_nominal
    lo, hi = CommandLimits().height_range(params)
    up, down = min(h0 + 0.08, hi), max(h0 - 0.08, lo)
    k = lambda *rows: [(t, v, w, h0 if h is None else h) for t, v, w, h in rows]  # noqa: E731
    families = {
        "hold": k((0, 0, 0, None), (8, 0, 0, None)),
        "steps": k((0, 0, 0, None), (1, 0, 0, None), (1, 0.2, 0, None), (3, 0.2, 0, None), (3, 0, 0, None),
                   (4.5, 0, 0, None), (4.5, -0.2, 0, None), (6.5, -0.2, 0, None), (6.5, 0, 0, None), (8, 0, 0, None)),
        "ramps": k((0, 0, 0, None), (1, 0, 0, None), (3, 0.6, 0, None), (4, 0.6, 0, None), (6.5, -0.3, 0, None),
                   (7.5, 0, 0, None), (8, 0, 0, None)),
        "turn_in_place": k((0, 0, 0, None), (1, 0, 0, None), (1, 0, 1.0, None), (3, 0, 1.0, None), (3, 0, 0, None),
                           (4.5, 0, 0, None), (4.5, 0, -1.0, None), (6.5, 0, -1.0, None), (6.5, 0, 0, None),
                           (8, 0, 0, None)),
        "s_curve": k((0, 0, 0, None), (1.5, 0.3, 0, None), (2.5, 0.3, 0.8, None), (3.5, 0.3, 0.8, None),
                     (5, 0.3, -0.8, None), (6, 0.3, -0.8, None), (7, 0.3, 0, None), (8, 0.3, 0, None)),
        "height": k((0, 0, 0, None), (1, 0, 0, None), (1 + (up - h0) / 0.1, 0, 0, up), (3, 0, 0, up),
                    (3 + (up - down) / 0.1, 0, 0, down), (6.5, 0, 0, down), (6.5 + (h0 - down) / 0.1, 0, 0, None),
                    (8, 0, 0, None)),
        "combined": k((0, 0, 0, None), (1, 0, 0, None), (2.5, 0.4, 0.6, h0 + 0.05), (4, 0.4, 0.6, h0 + 0.05),
                      (5.5, 0.2, -0.6, h0 - 0.05), (6.5, 0.2, -0.6, h0 - 0.05), (7.5, 0, 0, None), (8, 0, 0, None)),
    }
    suite = {name: CommandSchedule(knots, name) for name, knots in families.items()}
    for schedule in suite.values():  # every knot a command the controllers accept
        for row in schedule.knots:
            check_command(row[1:], params)
    return suite


#: The segment kinds a :class:`CommandFamily` draws, as :func:`command_suite` names its families.
SEGMENT_KINDS = ("hold", "step", "ramp", "turn_in_place", "s_curve")


@dataclass(frozen=True)
class CommandFamily:
    """Random command schedules, one per episode, that change mid-episode as a joystick would.

    An episode starts at rest at the nominal height for ``lead_in`` seconds, then runs segments of
    ``segment`` seconds (uniform), each of a kind drawn from :data:`SEGMENT_KINDS` until ``duration``:

    * ``hold``: the current command held;
    * ``step``: a step to a new (v, ω), uniform within ±``v_max``, ±``omega_max``;
    * ``ramp``: a linear ramp to a new (v, ω, h), changing at most ``ramp_rates`` (m/s², rad/s², m/s);
    * ``turn_in_place``: a step to v = 0 and |ω| in [``omega_max``/3, ``omega_max``], either sign;
    * ``s_curve``: the speed held (or, at rest, a step to a forward speed) while ω ramps from +a to −a.

    A segment that would leave less than the shortest one before ``duration`` runs to it. Heights stay within
    ``h_span`` of the nominal and inside :class:`CommandLimits`; every knot is checked with :func:`check_command`.
    """

    duration: float = 8.0
    lead_in: tuple[float, float] = (0.5, 1.5)
    segment: tuple[float, float] = (1.0, 2.5)
    v_max: float = 0.6
    omega_max: float = 1.0
    h_span: float = 0.06
    ramp_rates: tuple[float, float, float] = (0.3, 0.6, 0.1)
    kinds: tuple[str, ...] = SEGMENT_KINDS

    def __post_init__(self) -> None:
        if len(self.ramp_rates) != 3 or not all(isinstance(r, (int, float)) and math.isfinite(r) and r > 0
                                                for r in self.ramp_rates):
            raise ValueError(f"command family ramp_rates must be three positive numbers (m/s², rad/s², m/s), "
                             f"got {self.ramp_rates!r}")
        for name in ("duration", "v_max", "omega_max", "h_span"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ValueError(f"command family {name} must be a finite number >= 0, got {value!r}")
        if not self.duration > 0:
            raise ValueError(f"command family duration must be positive, got {self.duration!r}")
        for name in ("lead_in", "segment"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo <= hi) or (name == "segment" and lo <= 0):
                raise ValueError(f"command family {name} must be [lo, hi] with 0 {'<' if name == 'segment' else '<='} "
                                 f"lo <= hi [s], got {getattr(self, name)!r}")
        limits = CommandLimits()
        if self.v_max > limits.v_max or self.omega_max > limits.omega_max:
            raise ValueError(f"command family v_max {self.v_max} / omega_max {self.omega_max} exceed what the "
                             f"controllers accept ({limits.v_max} m/s, {limits.omega_max} rad/s)")
        bad = sorted(set(self.kinds) - set(SEGMENT_KINDS))
        if bad or not self.kinds:
            raise ValueError(f"command family kinds must be a non-empty list of {SEGMENT_KINDS}, got {self.kinds!r}")

    def sample(self, rng: np.random.Generator, params: EWIP2Params = EWIP2Params()) -> CommandSchedule:
        """One episode's schedule, drawn from ``rng``."""
        h0 = params.side.link_length_nominal
        lo, hi = CommandLimits().height_range(params)
        h_lo, h_hi = max(lo, h0 - self.h_span), min(hi, h0 + self.h_span)
        t = float(rng.uniform(*self.lead_in))
        v, w, h = 0.0, 0.0, h0
        knots = [(0.0, v, w, h), (t, v, w, h)]
        while t < self.duration - 1e-9:
            kind = self.kinds[int(rng.integers(len(self.kinds)))]
            span = float(rng.uniform(*self.segment))
            if self.duration - (t + span) < self.segment[0]:
                span = self.duration - t
            end = t + span
            if kind == "hold":
                knots.append((end, v, w, h))
            elif kind in ("step", "turn_in_place"):
                if kind == "step":
                    v, w = float(rng.uniform(-self.v_max, self.v_max)), float(rng.uniform(-self.omega_max, self.omega_max))
                else:
                    v, w = 0.0, float(rng.choice([-1.0, 1.0]) * rng.uniform(self.omega_max / 3, self.omega_max))
                knots += [(t, v, w, h), (end, v, w, h)]
            elif kind == "ramp":
                dv, dw, dh = (rate * span for rate in self.ramp_rates)
                v = float(rng.uniform(max(-self.v_max, v - dv), min(self.v_max, v + dv)))
                w = float(rng.uniform(max(-self.omega_max, w - dw), min(self.omega_max, w + dw)))
                h = float(rng.uniform(max(h_lo, h - dh), min(h_hi, h + dh)))
                knots.append((end, v, w, h))
            else:   # s_curve
                if abs(v) < 0.1:
                    v = float(rng.uniform(0.1, self.v_max)) if self.v_max >= 0.1 else v
                    knots.append((t, v, w, h))
                a = float(rng.uniform(self.omega_max / 3, self.omega_max))
                knots += [(t + span / 3, v, a, h), (t + 2 * span / 3, v, -a, h)]
                w = -a
                knots.append((end, v, w, h))
            t = end
        schedule = CommandSchedule(knots, "random")
        for row in schedule.knots:
            check_command(row[1:], params)
        return schedule
