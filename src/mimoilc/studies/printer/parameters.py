"""Physical parameters of the printer surrogate: the "true" machine and the design model.

:class:`PrinterParameters` holds the 16 physical parameters of the gantry surrogate of
:mod:`mimoilc.studies.printer.model` (masses, stiffnesses, damping, motor constants, geometry
and the loop delay; the class defaults are the "true" machine ``P``);
:func:`perturbed_parameters` gives those of the design model ``P^`` (the stated
:data:`PERTURBATIONS` and a catalogue motor constant); the Monte Carlo study draws machines
around the defaults (:mod:`mimoilc.studies.printer.monte_carlo`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from mimoilc.errors import DesignError, NonFiniteError

__all__ = ["PrinterParameters", "PERTURBATIONS", "printer_parameters", "perturbed_parameters"]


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

    Returns
    -------
    PrinterParameters

    Examples
    --------
    The moved mass, the uniform-beam yaw inertia ``m_g L^2 / 12``, motor 2 5 % weaker than
    motor 1, and the first bending frequency of the free beam [Hz]:

    >>> import numpy as np
    >>> p = printer_parameters()
    >>> p.total_mass, p.gantry_yaw_inertia == p.gantry_mass * p.span ** 2 / 12
    (115.0, True)
    >>> p.motor_constant_2 / p.motor_constant_1, round(p.bending_frequency / (2 * np.pi), 1)
    (0.95, 39.7)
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
