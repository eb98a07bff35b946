"""One design entry point, :func:`design`, backed by a registry of methods.

Each method is registered with :func:`register_method` under the name the CLI uses
(``--method NAME``). A method function has the signature
``fn(sp, *, preview, Q, **options) -> DesignResult`` where ``sp`` is a ``StateSpaceModel`` (or an
``FRF`` for methods registered with ``accepts_frf=True``). Later subpackages (learning laws,
FRF-based designs) register their own methods by importing this module; the registry itself
imports only the built-in design modules.

Examples
--------
>>> import mimoilc as mi
>>> from mimoilc.studies.example7 import example7_plant
>>> d = mi.design(example7_plant(), "mimo-zpetc")
>>> d.filter.preview >= 0
True
>>> "hinf" in mi.available_methods()
True
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from mimoilc import _validate
from mimoilc.core.filters import ZeroPhaseFilter
from mimoilc.core.frf import FRF, as_frf, is_frd
from mimoilc.core.systems import as_model
from mimoilc.errors import OptionError
from mimoilc.hinf.convex import design_hinf_convex
from mimoilc.hinf.design import design_hinf
from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc
from mimoilc.inversion.zmetc import design_mimo_zmetc
from mimoilc.inversion.zpetc import design_multiloop_zpetc
from mimoilc.learning.frf_inverse import design_frf_inverse
from mimoilc.learning.norm_optimal_design import design_norm_optimal

__all__ = ["MethodSpec", "register_method", "available_methods", "method_spec", "design"]


@dataclass(frozen=True)
class MethodSpec:
    """A registered design method.

    Attributes
    ----------
    name : str
        The name used by :func:`design` and ``mimoilc design --method``.
    function : callable
        ``fn(sp, *, preview, Q, **options)``.
    accepts_frf : bool
        Whether ``sp`` may be an :class:`~mimoilc.FRF` (measured data) instead of a model.
    needs_preview : bool
        Whether ``preview`` must be given.
    uses_preview : bool
        Whether ``preview`` is used at all (ZPETC-type methods choose their own).
    lti : bool
        Whether the result carries an LTI filter ``L = z^p Lbar`` (``result.filter``).
    description : str
        One line for help texts.

    Examples
    --------
    >>> spec = method_spec("hinf")
    >>> spec.needs_preview, spec.accepts_frf, spec.lti
    (True, False, True)
    """

    name: str
    function: Callable[..., Any]
    accepts_frf: bool = False
    needs_preview: bool = False
    uses_preview: bool = True
    lti: bool = True
    description: str = ""


_REGISTRY: dict[str, MethodSpec] = {}


def register_method(name: str, *, accepts_frf: bool = False, needs_preview: bool = False,
                    uses_preview: bool = True, lti: bool = True,
                    description: str = "") -> Callable:
    """Decorator: register ``fn(sp, *, preview, Q, **options)`` as design method ``name``.

    Parameters
    ----------
    name : str
        The method's name in :func:`design` and ``mimoilc design --method``.
    accepts_frf, needs_preview, uses_preview, lti : bool
        The method's properties (see :class:`MethodSpec`).
    description : str
        One line for help texts.

    Returns
    -------
    callable
        The decorator; it registers ``fn`` and returns it unchanged.

    Examples
    --------
    >>> @register_method("example-inverse", accepts_frf=True, description="demo")
    ... def _example(sp, *, preview, Q, **options):
    ...     return None
    >>> method_spec("example-inverse").function is _example
    True
    >>> "example-inverse" in available_methods()
    True
    >>> del _REGISTRY["example-inverse"]   # leave the registry as it was
    """

    def deco(fn: Callable) -> Callable:
        _REGISTRY[name] = MethodSpec(name, fn, accepts_frf, needs_preview, uses_preview, lti,
                                     description)
        return fn

    return deco


def available_methods() -> tuple[str, ...]:
    """Names of the registered design methods, in registration order.

    Examples
    --------
    >>> "mimo-zpetc" in available_methods()
    True
    """
    return tuple(_REGISTRY)


def method_spec(name: str) -> MethodSpec:
    """The :class:`MethodSpec` of ``name`` (:class:`~mimoilc.errors.OptionError` if unknown).

    Parameters
    ----------
    name : str
        A registered method (:func:`available_methods`).

    Returns
    -------
    MethodSpec

    Raises
    ------
    OptionError
        ``name`` is not registered.

    Examples
    --------
    >>> method_spec("mimo-zpetc").uses_preview
    False
    >>> method_spec("zpetc")
    Traceback (most recent call last):
    ...
    mimoilc.errors.OptionError: method must be one of 'multiloop-zpetc', 'mimo-zpetc', ...; got 'zpetc'
    """
    _validate.choice(name, _REGISTRY, "method")
    return _REGISTRY[name]


def design(sp: Any, method: str, *, preview: int | None = None,
           Q: ZeroPhaseFilter | None = None, **options: Any):
    """Design a learning filter (or law) for ``sp`` with the named method.

    Parameters
    ----------
    sp : StateSpaceModel, control.StateSpace, scipy.signal.dlti or FRF
        The process sensitivity ``SP`` (``p x q``), discrete time; an FRF only for methods that
        accept measured data (``hinf-convex``).
    method : str
        One of :func:`available_methods`: ``multiloop-zpetc`` (E9 per loop), ``mimo-zpetc``
        (E10), ``mimo-zmetc``, ``hinf`` (E11, SB10DD), ``hinf-convex`` (E11, convex, FRF).
    preview : int, optional
        Preview [samples]; required by the H-infinity methods, not used by ZPETC/ZMETC (which
        choose the preview from the plant's delay; giving one is an error there).
    Q : ZeroPhaseFilter, optional
        Robustness filter the design takes into account (H-infinity); ``None`` is ``Q = I``.
    **options
        Passed to the method's design function (for instance ``zero_phase="per-factor"`` for
        ``mimo-zpetc``).

    Returns
    -------
    DesignResult
        The method's result: ``.filter`` (a ``PreviewFilter``) for LTI designs, with what
        was achieved and verified.

    Raises
    ------
    OptionError
        Unknown method, a preview where the method takes none, or a missing one.

    Examples
    --------
    >>> import mimoilc as mi
    >>> from mimoilc.studies.example7 import example7_plant
    >>> mi.design(example7_plant(), "multiloop-zpetc").filter.shape
    (2, 2)
    """
    spec = method_spec(method)
    if is_frd(sp):  # control.FrequencyResponseData (rad/s, its dt) -> FRF (rad/sample)
        sp = as_frf(sp)
    if isinstance(sp, FRF):
        if not spec.accepts_frf:
            raise OptionError(f"method {method!r} needs a model; only "
                              + ", ".join(n for n, s in _REGISTRY.items() if s.accepts_frf)
                              + " design from FRF data")
    else:
        sp = as_model(sp)
    if preview is not None:
        if not spec.uses_preview:
            raise OptionError(f"method {method!r} chooses its own preview from the plant's "
                              f"delay; do not give preview={preview!r}")
        preview = _validate.preview(preview)
    elif spec.needs_preview:
        raise OptionError(f"method {method!r} needs a preview (samples)")
    return spec.function(sp, preview=preview, Q=Q, **options)


#: Bounded work: sizes beyond which a design would run for many minutes or hours; the design
#: functions themselves refuse them up front (:class:`~mimoilc.errors.ResourceError`, the limit
#: in the message), so a direct call is guarded as a call through :func:`design`.
MAX_HINF_STATES = _validate.MAX_HINF_STATES
MAX_CONVEX_FREQUENCIES = _validate.MAX_CONVEX_FREQUENCIES
MAX_MIMO_ZPETC_STATES = _validate.MAX_EXACT_STATES


@register_method("multiloop-zpetc", uses_preview=False,
                 description="ZPETC per loop on the diagonal of SP (E9)")
def _multiloop(sp, *, preview, Q, **options):
    return design_multiloop_zpetc(sp, **options)


@register_method("mimo-zpetc", uses_preview=False,
                 description="MIMO ZPETC from the exact Smith form (E10)")
def _mimo_zpetc(sp, *, preview, Q, **options):
    return design_mimo_zpetc(sp, **options)


@register_method("mimo-zmetc", uses_preview=False,
                 description="MIMO ZMETC (magnitude matching, all-pass phase)")
def _mimo_zmetc(sp, *, preview, Q, **options):
    return design_mimo_zmetc(sp, **options)


@register_method("hinf", needs_preview=True,
                 description="H-infinity with preview (E11), SLICOT SB10DD")
def _hinf(sp, *, preview, Q, **options):
    return design_hinf(sp, preview, Q, **options)


@register_method("hinf-convex", needs_preview=True, accepts_frf=True,
                 description="H-infinity with preview (E11), convex, from a model or FRF")
def _hinf_convex(sp, *, preview, Q, **options):
    return design_hinf_convex(sp, preview, Q, **options)


@register_method("norm-optimal", uses_preview=False, lti=False,
                 description="norm-optimal ILC for a trial length (lifted cost, O(N) Riccati)")
def _norm_optimal(sp, *, preview, Q, trial_length=None, **options):
    if Q is not None:
        raise OptionError("method 'norm-optimal' takes no robustness filter Q (its weights set "
                          "the robustness)")
    if trial_length is None:
        raise OptionError("method 'norm-optimal' needs trial_length (samples)")
    return design_norm_optimal(sp, trial_length, **options)


@register_method("frf-inverse", uses_preview=False, accepts_frf=True, lti=False,
                 description="regularised inverse of the measured FRF, applied by FFT (no model)")
def _frf_inverse(sp, *, preview, Q, **options):
    return design_frf_inverse(sp, Q, **options)
