"""The central pattern generator (§3.3, Fig. 2): a clock oscillator with Lift and Phase outputs."""

from __future__ import annotations

from ._jit import njit


@njit
def burst_shape(phi: float, bl: float, softness: float) -> float:
    """Unit-amplitude burst over one cycle, phi in [0, 1).

    Linear ramps of width `softness` put the half-amplitude points at phi = 0 and phi = bl.
    The rising ramp starts at the end of the previous cycle (phi = 1 - softness/2), so phi is
    unwrapped there; bl + softness < 1 keeps the two ramps apart.
    """
    x = phi - 1.0 if phi >= 1.0 - softness else phi
    if softness <= 0.0:
        return 1.0 if 0.0 <= x < bl else 0.0
    rise = 0.5 + x / softness
    fall = 0.5 + (bl - x) / softness
    v = rise if rise < fall else fall
    if v < 0.0:
        return 0.0
    if v > 1.0:
        return 1.0
    return v


@njit
def phase_pulse(phi: float, width: float) -> float:
    """The Phase output: 1 during the first `width` of each cycle, else 0."""
    return 1.0 if phi < width else 0.0


@njit
def advance_phase(phi: float, dt: float, period: float) -> tuple[float, bool]:
    """Advance the clock by dt; returns the new phase and whether a new cycle began."""
    phi = phi + dt / period
    if phi >= 1.0:
        return phi - 1.0, True
    return phi, False
