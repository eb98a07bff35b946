"""First-principles surrogate of the Oce Arizona 550 GT flatbed printer (the source's published facts; tutorial: Studies).

The printer's parameters are not public; this module builds a documented 2x2 surrogate with the
published properties: 12 continuous states, ``Ts = 1 ms``, inputs two motor currents [A],
outputs the translation ``x`` [m] and the rotation ``phi`` [rad] of the gantry, and a loop delay
of a tenth of a sample that puts two sampling zeros near ``z = -1.44`` (the source's published facts). The physical parameters
(true machine and design model) are in :mod:`mimoilc.studies.printer.parameters`, re-exported
here.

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

import numpy as np

from mimoilc.core.frf import FRF
from mimoilc.core.systems import StateSpaceModel
from mimoilc.errors import DesignError, ShapeError
from mimoilc.studies.printer.discretise import zoh_with_input_delay
from mimoilc.studies.printer.parameters import (  # re-exported: the model's parameters
    PERTURBATIONS,
    PrinterParameters,
    perturbed_parameters,
    printer_parameters,
)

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
    import control  # slow to import; only this reference model needs it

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

    Examples
    --------
    Without noise the "measurement" is the plant's response on the grid, which ends at the
    Nyquist frequency; the default noise is 2 % of each output's largest element:

    >>> import numpy as np
    >>> frf, exact = measured_frf(), measured_frf(noise=0.0)
    >>> frf.data.shape, round(frf.w[-1] / np.pi, 12)
    ((400, 2, 2), 1.0)
    >>> bool(np.allclose(exact.data, printer_plant().freqresp(exact.w), rtol=1e-12, atol=0))
    True
    >>> scale = np.max(np.abs(exact.data), axis=2, keepdims=True)
    >>> round(float(np.sqrt(np.mean(np.abs((frf.data - exact.data) / scale) ** 2))), 2)
    0.02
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
