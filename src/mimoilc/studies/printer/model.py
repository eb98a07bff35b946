"""First-principles surrogate of the Oce Arizona 550 GT flatbed printer (the source's published facts; tutorial: Studies).

The printer's parameters are not public; this module builds a documented 2x2 surrogate with the
published properties: 12 continuous states, ``Ts = 1 ms``, inputs two motor currents [A],
outputs the translation ``x`` [m] and the rotation ``phi`` [rad] of the gantry, and a loop delay
of a tenth of a sample that puts two sampling zeros near ``z = -1.44`` (the source's published facts).

Mechanics (top view; the print direction is x, the gantry spans y)::

        y = -span/2                  y = +span/2
    x1 |#|~~k_e~~[========= gantry beam =========]~~k_e~~|#| x2
       |#|           (m_g, J_g, bending w_b)             |#|
      drive 1               |~k_c~[carriage m_c]        drive 2
      F1 = k_m1 i1          |<-- y_c -->|              F2 = k_m2 i2

* two drive blocks (linear-motor forcer, bearing carriages, encoder head; mass ``m_d`` each) run
  on guides at ``y = -span/2`` and ``y = +span/2`` (viscous guide friction ``c_f``); the motor
  forces act on them;
* the gantry beam (mass ``m_g``, yaw inertia ``J_g``) is joined to each drive block by a compliant
  connection (stiffness ``k_e``, damping ``c_e``) and has one flexible bending mode in the print
  direction (pinned-pinned shape ``psi(y) = cos(pi y / span)``, bending stiffness ``EI``, modal
  damping ratio ``zeta_b``);
* the carriage (print head, mass ``m_c``) sits at ``y = y_c`` on the beam, attached by a compliant
  guide (``k_c``, ``c_c``).

Six degrees of freedom ``q = [x1, x2, x_g, phi_g, x_c, w_b]`` (drive blocks, beam centre
translation and yaw, carriage, bending amplitude at mid-span) give 12 continuous states.
The mass matrix follows from the kinetic energy of the beam, ``1/2 int rho A (x_g + y phi_g +
psi(y) w_b)^2 dy``, which couples ``x_g`` and ``w_b`` through ``int psi dy = 2 span / pi``.

**Actuation.** The servo amplifiers are driven in common / differential mode, the usual current
split of a dual-drive gantry: the plant inputs are the common-mode current ``i_x`` [A] and the
differential-mode current ``i_phi`` [A], and the two motor currents are ``i1 = i_x - i_phi``,
``i2 = i_x + i_phi``. This wiring is fixed and geometric (it does not use any model parameter).

**Sensors.** Linear encoders on the two drive blocks (collocated with the motor forces):
``x = (x1 + x2) / 2`` and ``phi = (x2 - x1) / span``. Collocation makes ``C B = 0`` with ``C A B``
invertible (vector relative degree two), so the sampled plant has one pair of double-integrator
sampling zeros per channel.

**Causes of interaction** (both physical, neither tuned to a target): the carriage's mass sits at
``y_c`` away from the gantry's symmetry axis, so the centre of mass is off-centre and a
common-mode force also turns the gantry (and a torque also translates it); and the two motors'
force constants differ (``k_m1 != k_m2``), so the common-mode current also makes a torque.
The flexible modes (about 35, 50, 72 and 113 Hz with the nominal parameters, see
:func:`printer_modes`) mix drive-block, yaw and carriage motion and carry the strongest coupling.

**Loop delay.** A computational delay ``tau`` (0.1 ms = 0.1 Ts) at the plant input, discretised
exactly with the zero-order hold (:func:`zoh_with_input_delay`). A ZOH double integrator
with input delay ``alpha Ts`` has sampling zeros at the roots of
``(1 - alpha)^2 z^2 + (1 + 2 alpha - 2 alpha^2) z + alpha^2``; for ``alpha = 0.1``, ``z = -1.448``.
The discrete plant has ``12 + 2 = 14`` states (one state per input holds the previous sample's
input, which still acts during the first ``tau`` of each sample).

References
----------
The source (the published facts this surrogate reproduces; the machine's own
parameters are not public). K. J. Astrom, P. Hagander, J. Sternby, "Zeros of sampled systems",
Automatica 20(1), 31-38, 1984 (sampling zeros of a ZOH double integrator).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import control
import numpy as np

from mimoilc.core.frf import FRF
from mimoilc.core.systems import StateSpaceModel
from mimoilc.errors import DesignError, NonFiniteError, ShapeError
from mimoilc.studies.printer.discretise import zoh_with_input_delay

__all__ = [
    "PrinterParameters",
    "PERTURBATIONS",
    "printer_parameters",
    "perturbed_parameters",
    "mechanical_matrices",
    "printer_modes",
    "continuous_plant",
    "zoh_with_input_delay",
    "printer_plant",
    "measured_frf",
    "OUTPUT_NAMES",
    "INPUT_NAMES",
]

#: Output names and units of the printer plant, in order.
OUTPUT_NAMES = ("x [m]", "phi [rad]")
#: Input names and units of the printer plant, in order.
INPUT_NAMES = ("i_x [A]", "i_phi [A]")

#: Number of mechanical degrees of freedom (12 continuous states).
N_DOF = 6


@dataclass(frozen=True)
class PrinterParameters:
    """Physical parameters of the printer surrogate (defaults: the "true" machine).

    Parameters
    ----------
    span : float
        ``L`` [m], distance between the two drive axes (gantry length between the drives).
    drive_mass : float
        ``m_d`` [kg], mass of each drive block (forcer, bearing carriages, bracket, encoder head).
    gantry_mass : float
        ``m_g`` [kg], mass of the gantry beam.
    gantry_yaw_inertia : float
        ``J_g`` [kg m^2], yaw inertia of the beam about its centre (a uniform beam has
        ``m_g L^2 / 12``, 31.25 kg m^2 for the defaults).
    carriage_mass : float
        ``m_c`` [kg], mass of the carriage with the print heads.
    carriage_offset : float
        ``y_c`` [m], position of the carriage along the beam measured from the beam centre
        towards drive 2 (the operating point of the x move); ``|y_c| < L / 2``. The default
        0.8 m has the carriage printing over the outer part of the bed, 0.45 m from drive 2.
        The interaction grows with ``|y_c|``: at 0.8 m it alone makes multi-loop ZPETC with
        ``Q = I`` diverge even when designed on the exact diagonal of the true ``SP``
        (spectral radius of ``I - L SP`` about 1.16 near 21.6 Hz); at 0.6 m that radius is
        0.97 and only the model error makes the design diverge.
    drive_stiffness : float
        ``k_e`` [N/m], stiffness in x of each beam-to-drive-block connection.
    drive_damping : float
        ``c_e`` [N s/m], damping of each beam-to-drive-block connection.
    carriage_stiffness : float
        ``k_c`` [N/m], stiffness in x of the carriage guide on the beam.
    carriage_damping : float
        ``c_c`` [N s/m], damping of the carriage guide.
    bending_stiffness : float
        ``EI`` [N m^2], bending stiffness of the beam in the x direction; the first
        (pinned-pinned) bending frequency of the free beam is ``(pi/L)^2 sqrt(EI L / m_g)``.
    bending_damping_ratio : float
        ``zeta_b`` [-], modal damping ratio of the bending mode.
    guide_friction : float
        ``c_f`` [N s/m], viscous friction of each drive block's guide.
    motor_constant_1 : float
        ``k_m1`` [N/A], force constant of motor 1 (at ``y = -L/2``).
    motor_constant_2 : float
        ``k_m2`` [N/A], force constant of motor 2 (at ``y = +L/2``); 5 % below motor 1 on the
        true machine (a production tolerance of magnet and coil units).
    loop_delay : float
        ``tau`` [s], computational delay between sampling and the amplifier update; 0.1 ms is
        0.1 Ts at 1 kHz.

    Raises
    ------
    DesignError
        A non-positive mass, inertia, stiffness, span or motor constant, a negative damping,
        friction or delay, or a carriage outside the span.
    NonFiniteError
        A NaN or inf parameter.

    Examples
    --------
    >>> PrinterParameters().motor_constant_2 < PrinterParameters().motor_constant_1
    True
    """

    span: float = 2.5
    drive_mass: float = 20.0
    gantry_mass: float = 60.0
    gantry_yaw_inertia: float = 31.25
    carriage_mass: float = 15.0
    carriage_offset: float = 0.8
    drive_stiffness: float = 1.0e6
    drive_damping: float = 250.0
    carriage_stiffness: float = 1.5e6
    carriage_damping: float = 250.0
    bending_stiffness: float = 6.0e5
    bending_damping_ratio: float = 0.02
    guide_friction: float = 30.0
    motor_constant_1: float = 60.0
    motor_constant_2: float = 57.0
    loop_delay: float = 1.0e-4

    _POSITIVE = (
        "span", "drive_mass", "gantry_mass", "gantry_yaw_inertia", "carriage_mass",
        "drive_stiffness", "carriage_stiffness", "bending_stiffness", "motor_constant_1",
        "motor_constant_2",
    )
    _NONNEGATIVE = (
        "drive_damping", "carriage_damping", "bending_damping_ratio", "guide_friction",
        "loop_delay",
    )

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            try:
                v = float(v)
            except (TypeError, ValueError):
                raise DesignError(
                    f"printer parameter {f.name} must be a number, got {v!r}"
                ) from None
            if not np.isfinite(v):
                raise NonFiniteError(f"printer parameter {f.name} is NaN or inf")
            object.__setattr__(self, f.name, v)
        for name in self._POSITIVE:
            if getattr(self, name) <= 0:
                raise DesignError(
                    f"printer parameter {name} must be > 0, got {getattr(self, name)!r}"
                )
        for name in self._NONNEGATIVE:
            if getattr(self, name) < 0:
                raise DesignError(
                    f"printer parameter {name} must be >= 0, got {getattr(self, name)!r}"
                )
        if abs(self.carriage_offset) >= self.span / 2:
            raise DesignError(
                f"carriage_offset {self.carriage_offset!r} m lies outside the span "
                f"(|y_c| < {self.span / 2:g} m)"
            )

    @property
    def bending_modal_mass(self) -> float:
        """``m_b = m_g / 2`` [kg], modal mass of the bending mode (shape ``cos(pi y / L)``)."""
        return self.gantry_mass / 2

    @property
    def bending_frequency(self) -> float:
        """``omega_b`` [rad/s], first bending frequency of the free pinned-pinned beam."""
        EI, L, m = self.bending_stiffness, self.span, self.gantry_mass
        return (np.pi / L) ** 2 * np.sqrt(EI * L / m)

    @property
    def total_mass(self) -> float:
        """``2 m_d + m_g + m_c`` [kg], the mass moved in x."""
        return 2 * self.drive_mass + self.gantry_mass + self.carriage_mass


#: The design model's parameter changes relative to the true machine, as multiplicative factors
#: (``P^`` uses ``factor * true value``). ``motor_constant_2`` is not a factor: the design model
#: assumes the catalogue value of motor 1 for both motors (see :func:`perturbed_parameters`).
PERTURBATIONS: dict[str, float] = {
    "drive_mass": 1.10,
    "gantry_mass": 1.10,
    "gantry_yaw_inertia": 1.10,
    "carriage_mass": 0.90,
    "drive_stiffness": 0.85,
    "carriage_stiffness": 1.15,
    "bending_stiffness": 1.10,
    "drive_damping": 1.20,
    "carriage_damping": 0.80,
    "bending_damping_ratio": 1.20,
    "guide_friction": 1.20,
}


def printer_parameters() -> PrinterParameters:
    """Parameters of the "true" printer ``P`` (the class defaults).
    """
    return PrinterParameters()


def perturbed_parameters(true: PrinterParameters | None = None) -> PrinterParameters:
    """Parameters of the design model ``P^``: the true ones with stated perturbations.

    Masses and inertia +10 % (gantry, drive blocks) and -10 % (carriage); drive-connection
    stiffness -15 %, carriage-guide stiffness +15 %, bending stiffness +10 %; damping +20 %
    (drive connection, bending, guide friction) and -20 % (carriage guide); and both motor force
    constants at the catalogue value of motor 1 (the true motor 2 is 5 % weaker, so the model
    misses the drive asymmetry). Geometry (span, carriage offset) and the loop delay are exact.

    Parameters
    ----------
    true : PrinterParameters, optional
        The true parameters; default :func:`printer_parameters`.

    Returns
    -------
    PrinterParameters

    Examples
    --------
    >>> true, model = printer_parameters(), perturbed_parameters()
    >>> model.motor_constant_2 == true.motor_constant_1, model.span == true.span
    (True, True)
    """
    p = printer_parameters() if true is None else true
    changes = {name: factor * getattr(p, name) for name, factor in PERTURBATIONS.items()}
    changes["motor_constant_2"] = p.motor_constant_1
    return replace(p, **changes)


def mechanical_matrices(params: PrinterParameters | None = None):
    """Second-order model ``M q'' + D q' + K q = B_q u``, ``y = C_q q``.

    Parameters
    ----------
    params : PrinterParameters, optional
        Default :func:`printer_parameters`.

    Returns
    -------
    M, D, K : ndarray, shape (6, 6)
        Mass [kg, kg m^2], damping and stiffness matrices (symmetric) in the coordinates
        ``q = [x1, x2, x_g, phi_g, x_c, w_b]`` ([m, m, m, rad, m, m]).
    B_q : ndarray, shape (6, 2)
        Generalised forces per unit input current ``[i_x, i_phi]`` [N/A].
    C_q : ndarray, shape (2, 6)
        Outputs ``[x, phi]`` from the coordinates.

    Examples
    --------
    >>> import numpy as np
    >>> M, D, K, B_q, C_q = mechanical_matrices()
    >>> M.shape, B_q.shape, C_q.shape, bool(np.allclose(M, M.T) and np.allclose(K, K.T))
    ((6, 6), (6, 2), (2, 6), True)
    """
    p = printer_parameters() if params is None else params
    L, yc = p.span, p.carriage_offset
    psi_c = np.cos(np.pi * yc / L)  # bending shape at the carriage
    M = np.diag([p.drive_mass, p.drive_mass, p.gantry_mass, p.gantry_yaw_inertia,
                 p.carriage_mass, p.bending_modal_mass])
    M[2, 5] = M[5, 2] = p.gantry_mass * 2 / np.pi  # rho A int psi dy
    # relative displacements across each spring (beam end point = x_g + y phi_g; psi = 0 there)
    d_end1 = np.array([1.0, 0, -1, L / 2, 0, 0])   # x1 - (x_g - L/2 phi_g)
    d_end2 = np.array([0, 1.0, -1, -L / 2, 0, 0])  # x2 - (x_g + L/2 phi_g)
    d_carr = np.array([0, 0, -1, -yc, 1.0, -psi_c])  # x_c - (x_g + y_c phi_g + psi(y_c) w_b)
    K = p.drive_stiffness * (np.outer(d_end1, d_end1) + np.outer(d_end2, d_end2)) \
        + p.carriage_stiffness * np.outer(d_carr, d_carr)
    D = p.drive_damping * (np.outer(d_end1, d_end1) + np.outer(d_end2, d_end2)) \
        + p.carriage_damping * np.outer(d_carr, d_carr)
    wb, mb = p.bending_frequency, p.bending_modal_mass
    K[5, 5] += mb * wb ** 2
    D[5, 5] += 2 * p.bending_damping_ratio * mb * wb
    D[0, 0] += p.guide_friction
    D[1, 1] += p.guide_friction
    # i1 = i_x - i_phi acts on block 1, i2 = i_x + i_phi on block 2
    B_q = np.zeros((N_DOF, 2))
    B_q[0] = [p.motor_constant_1, -p.motor_constant_1]
    B_q[1] = [p.motor_constant_2, p.motor_constant_2]
    C_q = np.zeros((2, N_DOF))
    C_q[0, :2] = [0.5, 0.5]
    C_q[1, :2] = [-1.0 / L, 1.0 / L]
    return M, D, K, B_q, C_q


def _continuous_matrices(p: PrinterParameters):
    M, D, K, B_q, C_q = mechanical_matrices(p)
    Minv_K = np.linalg.solve(M, K)
    Minv_D = np.linalg.solve(M, D)
    Minv_B = np.linalg.solve(M, B_q)
    n = N_DOF
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv_K, -Minv_D]])
    B = np.vstack([np.zeros((n, 2)), Minv_B])
    C = np.hstack([C_q, np.zeros((2, n))])
    return A, B, C, np.zeros((2, 2))


def printer_modes(params: PrinterParameters | None = None):
    """Natural frequencies and damping ratios of the flexible modes (delay-free, continuous).

    Parameters
    ----------
    params : PrinterParameters, optional
        Default: :func:`printer_parameters`.

    Returns
    -------
    freq_hz : ndarray, shape (4,)
        Undamped natural frequencies [Hz], ascending.
    damping : ndarray, shape (4,)
        Damping ratios [-].

    Examples
    --------
    >>> freq_hz, zeta = printer_modes()
    >>> freq_hz.shape, bool(np.all(np.diff(freq_hz) > 0)), bool(np.all((zeta > 0) & (zeta < 1)))
    ((4,), True, True)
    """
    A, _, _, _ = _continuous_matrices(printer_parameters() if params is None else params)
    ev = np.linalg.eigvals(A)
    ev = ev[ev.imag > 1e-6]
    order = np.argsort(np.abs(ev))
    ev = ev[order]
    return np.abs(ev) / (2 * np.pi), -ev.real / np.abs(ev)


def continuous_plant(params: PrinterParameters | None = None):
    """The delay-free continuous-time plant as a ``control.StateSpace`` (12 states).

    States ``[q, q']`` with ``q = [x1, x2, x_g, phi_g, x_c, w_b]``; inputs ``[i_x, i_phi]`` [A];
    outputs ``[x, phi]`` [m, rad]. The loop delay is *not* included (multiply the response by
    ``exp(-j omega tau)`` for it); use it as the Bode reference of :func:`printer_plant`.

    Parameters
    ----------
    params : PrinterParameters, optional
        Default: :func:`printer_parameters`.

    Returns
    -------
    control.StateSpace
        12 states, inputs ``i_x, i_phi``, outputs ``x, phi``.

    Examples
    --------
    >>> from mimoilc.studies.printer.model import continuous_plant
    >>> sys = continuous_plant()
    >>> sys.nstates, sys.ninputs, sys.noutputs
    (12, 2, 2)
    """
    A, B, C, D = _continuous_matrices(printer_parameters() if params is None else params)
    return control.ss(A, B, C, D, inputs=["i_x", "i_phi"], outputs=["x", "phi"])


def printer_plant(params: PrinterParameters | None = None, Ts: float = 1e-3) -> StateSpaceModel:
    """The discrete printer plant ``P`` (or ``P^`` with :func:`perturbed_parameters`).

    Parameters
    ----------
    params : PrinterParameters, optional
        Default :func:`printer_parameters` (the true machine).
    Ts : float
        Sampling time [s]; 1 ms for the printer.

    Returns
    -------
    StateSpaceModel
        2x2, inputs ``[i_x, i_phi]`` [A] (common- and differential-mode motor current),
        outputs ``[x, phi]`` [m, rad]; 14 states for the default delay 0.1 Ts (12 mechanical
        states plus the two held inputs of the previous sample), ``D = 0``.

    Raises
    ------
    SamplingTimeError
        ``Ts <= 0``.

    Examples
    --------
    >>> import numpy as np
    >>> P = printer_plant()
    >>> P, bool(np.all(P.D == 0))
    (StateSpaceModel(p=2, q=2, n=14, Ts=0.001), True)
    """
    p = printer_parameters() if params is None else params
    A, B, C, D = _continuous_matrices(p)
    return zoh_with_input_delay(A, B, C, D, Ts, p.loop_delay)


def measured_frf(params: PrinterParameters | None = None, *, n_freq: int = 400,
                 f_min_hz: float = 0.5, f_max_hz: float | None = None, noise: float = 0.02,
                 seed: int = 0, Ts: float = 1e-3) -> FRF:
    """A simulated FRF "measurement" of the printer: the exact response plus noise.

    The noise is output-referred complex Gaussian: at each frequency, output ``i``'s error has
    standard deviation ``noise * max_j |P_ij|`` in every element of row ``i`` (real and
    imaginary parts ``1/sqrt(2)`` of it each), as from an experiment whose excitation makes
    each output move comparably. Deterministic for a given ``seed``; no files are read.

    Parameters
    ----------
    params : PrinterParameters, optional
        The measured machine; default the true one.
    n_freq : int
        Number of frequencies, log-spaced from ``f_min_hz`` to ``f_max_hz``.
    f_min_hz, f_max_hz : float
        Grid limits [Hz]; ``f_max_hz`` defaults to the Nyquist frequency ``1 / (2 Ts)``.
    noise : float
        Relative noise level [-], ``>= 0`` (0 gives the exact response).
    seed : int
        Seed of ``numpy.random.default_rng``.
    Ts : float
        Sampling time [s].

    Returns
    -------
    FRF
        Grid in rad/sample, data ``(n_freq, 2, 2)`` [m/A, rad/A].

    Raises
    ------
    ShapeError
        ``n_freq < 2`` or a grid outside ``(0, 1 / (2 Ts)]``.
    DesignError
        ``noise < 0``.
    """
    if int(n_freq) != n_freq or n_freq < 2:
        raise ShapeError(f"n_freq must be an integer >= 2, got {n_freq!r}")
    if not np.isfinite(noise) or noise < 0:
        raise DesignError(f"noise must be >= 0, got {noise!r}")
    P = printer_plant(params, Ts)
    f_nyq = 1.0 / (2 * P.Ts)
    f_max = f_nyq if f_max_hz is None else float(f_max_hz)
    if not (0 < f_min_hz < f_max <= f_nyq * (1 + 1e-12)):
        raise ShapeError(
            f"FRF grid must satisfy 0 < f_min_hz < f_max_hz <= {f_nyq:g} Hz; got {f_min_hz!r}, "
            f"{f_max!r}"
        )
    f = np.geomspace(f_min_hz, min(f_max, f_nyq), int(n_freq))
    w = np.minimum(2 * np.pi * P.Ts * f, np.pi)
    H = P.freqresp(w)
    rng = np.random.default_rng(seed)
    scale = noise * np.max(np.abs(H), axis=2, keepdims=True)  # (n_freq, p, 1)
    e = (rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape)) / np.sqrt(2)
    return FRF(w, H + scale * e, P.Ts)
