"""Fourth-order (snap-limited) point-to-point reference profiles.

A fourth-order profile moves a distance ``D`` with bounded velocity, acceleration, jerk and snap.
It is built by integrating a piecewise-constant snap ``s(t) in {-s_p, 0, +s_p}`` four times
(the 15-segment profile of Lambrechts, Boerlage and Steinbuch, 2005), from four durations:

* ``t_s``: each constant-snap segment (the jerk ramps to ``j_p = s_p t_s``),
* ``t_j``: each constant-jerk segment (the acceleration reaches ``a_p = j_p (t_s + t_j)``),
* ``t_a``: each constant-acceleration segment (the velocity reaches
  ``v_p = a_p (2 t_s + t_j + t_a)``),
* ``t_v``: the constant-velocity segment (``D = v_p (4 t_s + 2 t_j + t_a + t_v)``).

The move lasts ``T = 8 t_s + 4 t_j + 2 t_a + t_v``. The durations are chosen in that order, each
as long as the bounds of the levels above and the distance allow (the usual time-optimal
sequential choice), so every bound holds: ``|v| <= v_max``, ``|a| <= a_max``, ``|j| <= j_max``,
``|s| <= s_max``. The position is evaluated in closed form at any instant (the switching times
need not be multiples of ``Ts``): the state ``[x, v, a, j]`` is propagated exactly from one
switching time to the next, and each sample is the quartic Taylor polynomial of its segment.
(This equals the sum of truncated powers ``x(t) = sum_k Delta s_k (t - t_k)_+^4 / 24`` but
avoids its cancellation at large ``t``.)

References
----------
P. Lambrechts, M. Boerlage, M. Steinbuch, "Trajectory planning and feedforward design for
electromechanical motion systems", Control Engineering Practice 13(2), 145-157, 2005.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mimoilc import _validate
from mimoilc.errors import DesignError, NonFiniteError, SamplingTimeError, ShapeError

__all__ = [
    "FourthOrderProfile",
    "design_fourth_order",
    "fourth_order_profile",
]


@dataclass(frozen=True)
class FourthOrderProfile:
    """A designed fourth-order move (see the module docstring for the construction).

    Attributes
    ----------
    distance : float
        Signed move distance [unit] (m or rad).
    t_s, t_j, t_a, t_v : float
        Segment durations [s].
    snap : float
        Peak snap ``s_p`` [unit/s^4] (positive; the sign of the move is in ``distance``).
    jerk, acceleration, velocity : float
        Peak jerk [unit/s^3], acceleration [unit/s^2] and velocity [unit/s] reached (positive).

    Examples
    --------
    >>> p = design_fourth_order(0.1, v_max=1.0, a_max=10.0, j_max=1000.0, s_max=1e5)
    >>> p.duration == 8 * p.t_s + 4 * p.t_j + 2 * p.t_a + p.t_v
    True
    >>> p.velocity <= 1.0, round(p.acceleration, 9), round(p.jerk, 6)   # a and j at their bounds
    (True, 10.0, 1000.0)
    """

    distance: float
    t_s: float
    t_j: float
    t_a: float
    t_v: float
    snap: float
    jerk: float
    acceleration: float
    velocity: float

    @property
    def duration(self) -> float:
        """``T = 8 t_s + 4 t_j + 2 t_a + t_v`` [s]."""
        return 8 * self.t_s + 4 * self.t_j + 2 * self.t_a + self.t_v

    def switching(self):
        """Snap switching times [s] and snap steps [unit/s^4] (signed by the move direction).

        Returns
        -------
        times : ndarray, shape (16,)
        steps : ndarray, shape (16,)
        """
        ts, tj, ta, tv = self.t_s, self.t_j, self.t_a, self.t_v
        # snap sequence over the 15 segments (+/-1 or 0), durations of each
        jerk_pulse = [(1, ts), (0, tj), (-1, ts)]
        neg_jerk_pulse = [(-1, ts), (0, tj), (1, ts)]
        acc_pulse = jerk_pulse + [(0, ta)] + neg_jerk_pulse
        neg_acc_pulse = neg_jerk_pulse + [(0, ta)] + jerk_pulse
        segments = acc_pulse + [(0, tv)] + neg_acc_pulse
        times, levels = [], []
        t = 0.0
        for level, dur in segments:
            times.append(t)
            levels.append(level)
            t += dur
        times.append(t)
        levels.append(0)
        levels = np.asarray(levels, dtype=float)
        steps = np.diff(np.concatenate([[0.0], levels]))
        sign = np.sign(self.distance) if self.distance != 0 else 0.0
        return np.asarray(times), sign * self.snap * steps

    def evaluate(self, t, derivative: int = 0) -> np.ndarray:
        """Position (or a derivative) at times ``t`` [s] measured from the start of the move.

        Parameters
        ----------
        t : array_like
            Times [s]; before 0 the profile rests at 0, after :attr:`duration` at ``distance``.
        derivative : int
            0 position, 1 velocity, 2 acceleration, 3 jerk, 4 snap.

        Returns
        -------
        ndarray, same shape as ``t``
        """
        if derivative not in (0, 1, 2, 3, 4):
            raise ShapeError(f"derivative must be 0..4, got {derivative!r}")
        t = np.asarray(t, dtype=float)
        times, steps = self.switching()
        snaps = np.cumsum(steps)[:-1]  # snap on each of the 15 segments
        # state [x, v, a, j] at each switching time, propagated segment by segment
        states = np.zeros((times.size, 4))
        for k, dur in enumerate(np.diff(times)):
            states[k + 1] = _propagate(states[k], snaps[k], dur)
        seg = np.clip(np.searchsorted(times, t, side="right") - 1, 0, snaps.size - 1)
        tau = np.clip(t - times[seg], 0.0, None)
        out = _taylor(states[seg], snaps[seg], tau, derivative)
        out = np.where(t < 0, 0.0, out)
        end = t >= self.duration
        if np.any(end):  # at rest after the move: exact end values
            out = np.where(end, self.distance if derivative == 0 else 0.0, out)
        return out


def _taylor(state, snap, tau, derivative):
    """Derivative ``derivative`` of the quartic with initial ``[x, v, a, j]`` and snap ``snap``.

    Horner evaluation of ``sum_c coeffs[c] tau^c / c!`` with ``coeffs = [x, v, a, j, snap]``
    shifted by ``derivative``.
    """
    state = np.asarray(state, dtype=float)
    coeffs = ([state[..., i] for i in range(4)] + [np.asarray(snap, dtype=float)])[derivative:]
    m = len(coeffs) - 1
    out = coeffs[m] + 0.0 * np.asarray(tau, dtype=float)
    for c in range(m - 1, -1, -1):
        out = coeffs[c] + out * tau / (c + 1)
    return out


def _propagate(state, snap, dur):
    """State ``[x, v, a, j]`` after ``dur`` seconds of constant snap."""
    return np.array([_taylor(state, snap, dur, d) for d in range(4)])


def design_fourth_order(distance: float, v_max: float, a_max: float, j_max: float,
                        s_max: float) -> FourthOrderProfile:
    """Segment durations of a time-optimal-by-level fourth-order move.

    Parameters
    ----------
    distance : float
        Signed distance [unit]; 0 gives a profile at rest.
    v_max, a_max, j_max, s_max : float
        Bounds on velocity [unit/s], acceleration [unit/s^2], jerk [unit/s^3] and snap
        [unit/s^4], all ``> 0``.

    Returns
    -------
    FourthOrderProfile

    Raises
    ------
    OptionError
        A non-positive bound.
    NonFiniteError
        NaN or inf input.

    Examples
    --------
    >>> p = design_fourth_order(0.1, 1.0, 10.0, 1000.0, 1e5)
    >>> round(p.t_s, 9), p.t_j, p.t_v   # no constant-jerk or constant-velocity segment
    (0.01, 0.0, 0.0)
    >>> design_fourth_order(0.1, -1.0, 10.0, 1000.0, 1e5)
    Traceback (most recent call last):
    ...
    mimoilc.errors.OptionError: v_max must be > 0, got -1.0
    """
    v_max, a_max, j_max, s_max = (_validate.positive(v, n) for v, n in (
        (v_max, "v_max"), (a_max, "a_max"), (j_max, "j_max"), (s_max, "s_max")))
    if not np.isfinite(distance):
        raise NonFiniteError("distance is NaN or inf")
    D = abs(float(distance))
    S = float(s_max)
    if D == 0:
        return FourthOrderProfile(float(distance), 0.0, 0.0, 0.0, 0.0, S, 0.0, 0.0, 0.0)
    # 1. snap time: limited by jerk, and by acc / vel / distance with the higher holds at zero
    t_s = min(j_max / S, np.sqrt(a_max / S), (v_max / (2 * S)) ** (1 / 3), (D / (8 * S)) ** 0.25)

    # 2. constant-jerk time, with t_a = t_v = 0
    def vel_j(tj):
        return S * t_s * (t_s + tj) * (2 * t_s + tj)

    def dist_j(tj):
        return 2 * vel_j(tj) * (2 * t_s + tj)

    t_j = max(0.0, a_max / (S * t_s) - t_s)
    for f, bound in ((vel_j, v_max), (dist_j, D)):
        if f(t_j) > bound * (1 + 1e-12):
            from scipy.optimize import brentq  # ~0.3 s to import; only these profiles need it

            t_j = brentq(lambda x, f=f, bound=bound: f(x) - bound, 0.0, t_j, xtol=1e-15,
                         rtol=1e-15)
    t_j = max(t_j, 0.0)
    j_p = S * t_s
    a_p = j_p * (t_s + t_j)
    T1 = 2 * t_s + t_j

    # 3. constant-acceleration time, with t_v = 0: D = a_p (T1 + ta) (2 T1 + ta)
    t_a = max(0.0, v_max / a_p - T1)
    if a_p * (T1 + t_a) * (2 * T1 + t_a) > D:
        # ta^2 + 3 T1 ta + 2 T1^2 - D / a_p = 0
        t_a = max(0.0, (-3 * T1 + np.sqrt(9 * T1 ** 2 - 4 * (2 * T1 ** 2 - D / a_p))) / 2)
    v_p = a_p * (T1 + t_a)
    T2 = 2 * T1 + t_a

    # 4. constant-velocity time
    t_v = max(0.0, D / v_p - T2)
    # close the small rounding gap so the end position is exact: rescale the snap
    d_reached = v_p * (T2 + t_v)
    S_final = S * D / d_reached
    j_p, a_p, v_p = [x * D / d_reached for x in (j_p, a_p, v_p)]
    return FourthOrderProfile(float(distance), float(t_s), float(t_j), float(t_a), float(t_v),
                              float(S_final), float(j_p), float(a_p), float(v_p))


def fourth_order_profile(distance: float, v_max: float, a_max: float, j_max: float,
                         s_max: float, Ts: float, n_samples: int, t_start: float = 0.0
                         ) -> np.ndarray:
    """Sampled position of a fourth-order point-to-point move.

    Parameters
    ----------
    distance : float
        Signed distance [unit] (m or rad).
    v_max, a_max, j_max, s_max : float
        Bounds [unit/s, unit/s^2, unit/s^3, unit/s^4], ``> 0``.
    Ts : float
        Sampling time [s], ``> 0``.
    n_samples : int
        Number of samples; sample ``k`` is at ``t = k Ts``.
    t_start : float
        Start of the move [s], ``>= 0``; the profile is 0 before it.

    Returns
    -------
    ndarray, shape (n_samples,)
        Position [unit]; ``distance`` at every sample after the move ends.

    Raises
    ------
    SamplingTimeError
        ``Ts <= 0``.
    ShapeError
        ``n_samples < 1``.
    DesignError
        A non-positive bound, a negative start, or a move that does not end within the trial
        (``t_start + duration > (n_samples - 1) Ts``).

    Examples
    --------
    >>> import numpy as np
    >>> x = fourth_order_profile(0.1, 1.0, 10.0, 1000.0, 1e5, Ts=1e-3, n_samples=300)
    >>> x.shape, float(x[0]), float(x[-1])   # at rest at 0, then at the distance
    ((300,), 0.0, 0.1)
    >>> bool(np.all(np.diff(x) >= 0)), bool(np.max(np.diff(x)) / 1e-3 <= 1.0)   # |v| <= v_max
    (True, True)
    """
    if not np.isfinite(Ts) or Ts <= 0:
        raise SamplingTimeError(f"sampling time must be > 0, got {Ts!r}")
    if int(n_samples) != n_samples or n_samples < 1:
        raise ShapeError(f"n_samples must be an integer >= 1, got {n_samples!r}")
    if not np.isfinite(t_start) or t_start < 0:
        raise DesignError(f"t_start must be >= 0 s, got {t_start!r}")
    prof = design_fourth_order(distance, v_max, a_max, j_max, s_max)
    t_end = (int(n_samples) - 1) * Ts
    if t_start + prof.duration > t_end * (1 + 1e-12):
        raise DesignError(
            f"the move takes {prof.duration:.4g} s from t = {t_start:g} s and does not end "
            f"within the trial of {t_end:.4g} s; lengthen the trial or raise the bounds"
        )
    t = np.arange(int(n_samples)) * Ts - t_start
    return prof.evaluate(t)
