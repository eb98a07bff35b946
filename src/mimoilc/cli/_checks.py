"""Checks shared by ``design`` and ``check``: the memory of the finite-trial check, one value
per reported zero, the sampling time of an FRF file, what a verdict on an FRF assumes, the
zero and running-sum fields of a design's report, where E6 applies (a diagonal ``L``), and the
verdict itself (:func:`verdict`: one implementation for both commands)."""

from __future__ import annotations

import numpy as np

from mimoilc import _validate
from mimoilc.analysis import criteria

# where E6 applies lives with the criteria (the fleet uses it too; re-exported here)
from mimoilc.analysis.e6_scope import (
    E6_NOT_DIAGONAL,
    is_diagonal_law,
    require_criterion_applies,
)

# the memory estimate of the finite-trial check lives with the check (re-exported here)
from mimoilc.analysis.finite_trial import finite_trial_bytes, require_trial_memory
from mimoilc.errors import OptionError

__all__ = ["finite_trial_bytes", "require_trial_memory", "one_value_per_zero",
           "frf_sampling_time", "FRF_ASSUMPTION", "NOISE_GAIN_SAMPLES", "is_diagonal_law",
           "require_criterion_applies", "e6_report", "E6_NOT_DIAGONAL", "finite_trial_line",
           "verdict", "FINITE_TRIAL_UNCHECKED"]


#: What a verdict on an FRF assumes (said in the text and in JSON ``assumes``).
FRF_ASSUMPTION = ("an FRF cannot show stability: this verdict holds only if the measured loop "
                  "(SP) is stable; check its poles on a model or on the machine")


#: Keys of the design's zero reports whose values are lists of zeros as ``[re, im]`` pairs.
_ZERO_LIST_KEYS = frozenset(["zeros", "stable", "unstable", "unstable_zeros", "compensated",
                             "inverted"])


def one_value_per_zero(fields, reference, rtol: float = 1e-9):
    """``fields`` with every reported zero replaced by the plant's own value of that zero.

    The design routes compute a zero again (from a loop's polynomial, the Smith form...), so one
    zero of ``SP`` would print as two numbers that differ in the last digits (``-1.0000000000000027``
    beside ``-0.9999999999967989``). A zero within ``rtol (1 + |z|)`` of a transmission zero of
    ``SP`` is reported as that zero; others (a loop's zero that ``SP`` does not have) are kept.

    Parameters
    ----------
    fields : dict
        JSON fields of the design (nested dicts and lists; zeros as ``[re, im]`` pairs under
        the keys of the zero reports).
    reference : array_like of complex
        The transmission zeros of ``SP`` (:meth:`StateSpaceModel.zeros`).
    rtol : float
        Relative tolerance of a match.

    Returns
    -------
    dict
        A copy of ``fields``.

    Examples
    --------
    >>> one_value_per_zero({"zeros": [[-1.0000000000027, 0.0], [0.2, 0.0]]}, [-1.0])
    {'zeros': [[-1.0, 0.0], [0.2, 0.0]]}
    """
    ref = np.asarray(reference, dtype=complex).ravel()

    def snap(pair):
        if ref.size == 0 or not (isinstance(pair, list) and len(pair) == 2):
            return pair
        z = complex(pair[0], pair[1])
        i = int(np.argmin(np.abs(ref - z)))
        if abs(ref[i] - z) <= rtol * (1.0 + abs(z)):
            return [float(ref[i].real), float(ref[i].imag)]
        return pair

    def walk(x, key=None):
        if isinstance(x, dict):
            return {k: walk(v, k) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            if key in _ZERO_LIST_KEYS and all(isinstance(v, list) and len(v) == 2 for v in x):
                return [snap(list(v)) for v in x]
            return [walk(v, key) for v in x]
        return x

    return walk(fields)


def frf_sampling_time(fields: dict, ts, path) -> dict:
    """The FRF fields with ``Ts`` from ``--ts`` when the file has none.

    For a CSV without a ``# Ts`` line, a ``.mat``/``.npz``/``.json`` without the field; refused
    when neither gives a sampling time or when both do and disagree.

    Parameters
    ----------
    fields : dict
        The FRF file's fields (:func:`mimoilc.io.load_fields`).
    ts : float or None
        ``--ts`` [s].
    path : str
        The file, for messages.

    Returns
    -------
    dict

    Examples
    --------
    >>> fields = frf_sampling_time({"freq_hz": [1.0], "data": [1.0]}, 1e-3, "f.csv")
    >>> float(fields["Ts"])
    0.001
    """
    if ts is None:
        if "Ts" not in fields:
            raise OptionError(f"{path}: the FRF has no sampling time (no '# Ts = ...' line or "
                              "Ts field); give it with --ts SECONDS")
        return fields
    ts = _validate.positive(ts, "--ts")
    if "Ts" in fields:
        try:
            file_ts = float(np.asarray(fields["Ts"], dtype=float).ravel()[0])
        except (TypeError, ValueError, IndexError):
            file_ts = None
        if file_ts is None or not np.isclose(file_ts, ts, rtol=1e-9, atol=0.0):
            raise OptionError(f"{path}: the file gives Ts = {fields['Ts']!s:.40} s, --ts gives "
                              f"{ts:g} s; drop --ts (or correct the file)")
        return fields
    return {**fields, "Ts": np.asarray(ts)}


#: Trial length [samples] the running sums' noise gain is quoted for without ``--trial-length``.
NOISE_GAIN_SAMPLES = 1000


def _zero_fields(d, trial_length: int | None = None) -> dict:
    """``inverted_zeros`` / ``compensated_zeros`` of the design and the noise gain of the running
    sums it carries for integrating loops (zeros of ``SP`` at ``z = 1``, issue 10 item 6)."""
    out = d.zero_report() if hasattr(d, "zero_report") else {}
    factor = getattr(d.filter, "integrators", None)
    if factor is not None:
        out["integrators"] = factor.as_dict()
        out["integrator_noise_gain_1000_samples"] = factor.noise_gain(NOISE_GAIN_SAMPLES)
        n = NOISE_GAIN_SAMPLES if trial_length is None else int(trial_length)
        out["integrator_noise_gain_samples"] = n  # the trial length when given
        out["integrator_noise_gain"] = factor.noise_gain(n)
        if not hasattr(d, "zero_report"):  # H-infinity: E11 solved on G~, D^-1 appended
            out["inverted_zeros"] = {"at_z_1_per_channel": list(factor.multiplicity),
                                     "how": d.info.get("reformulation", "") if hasattr(d, "info")
                                     else ""}
    return out


def e6_report(target, L, Q, criterion: str) -> tuple[dict, list[str]]:
    """E6 beside the verdict of ``check``: a verdict line for a diagonal ``L``, else informative.

    For a non-diagonal ``L`` (MIMO ZPETC, H-infinity) E6 is not a condition of anything, so it
    is printed without "holds"/"fails" and JSON says ``E6_applies: false`` with ``E6_note``.

    Parameters
    ----------
    target : StateSpaceModel or FRF, p x p
        ``SP`` (a non-square one gets no E6: empty results).
    L : PreviewFilter
    Q : ZeroPhaseFilter or None
    criterion : str
        The verdict's criterion (its line is not repeated).

    Returns
    -------
    fields : dict
        ``E6_max``, ``E6_worst_w``, ``E6_applies`` (and ``E6_note`` when it does not apply).
    lines : list of str

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.core.preview import PreviewFilter
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> g = StateSpaceModel(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)),
    ...                     np.array([[1.0, 0.5], [0.0, 1.0]]), 1.0)
    >>> L = PreviewFilter(StateSpaceModel(np.zeros((0, 0)), np.zeros((0, 2)),
    ...                   np.zeros((2, 0)), np.array([[1.0, -0.5], [0.0, 1.0]]), 1.0), 0)
    >>> fields, lines = e6_report(g, L, None, "E3")
    >>> fields["E6_applies"], lines[0]
    (False, 'E6 max 0.5 at w = 0 rad/sample (0 Hz): informative only, not a promise (E6 ignores...')
    """
    if target.shape[0] != target.shape[1]:
        return {}, []
    r6 = criteria.criterion("E6", target, L, Q)
    out = {"E6_max": r6.max, "E6_worst_w": r6.worst_w, "E6_applies": is_diagonal_law(L)}
    if out["E6_applies"]:
        return out, ([] if criterion == "E6" else [r6.describe()])
    out["E6_note"] = E6_NOT_DIAGONAL
    return out, [f"E6 max {criteria.format_criterion(r6.max)} at w = {r6.worst_w:.4g} "
                 f"rad/sample ({r6.worst_hz:.4g} Hz): informative only, not a promise "
                 f"({E6_NOT_DIAGONAL})"]


def finite_trial_line(lc, trial_length: int) -> str:
    """The text line of a finite-trial verdict (``design`` and ``check``).

    On the dense map the spectral radius says what it rests on: exact by structure, or dense
    eigenvalues with their accuracy; a radius within that accuracy of 1 is "not certified",
    never "converges" or "diverges" (:func:`mimoilc.analysis.radius.dense_radius_facts`).

    Parameters
    ----------
    lc : LiftedConvergence
    trial_length : int
        ``N`` [samples].

    Returns
    -------
    str

    Examples
    --------
    >>> from mimoilc.analysis.finite_trial import LiftedConvergence
    >>> lc = LiftedConvergence(50, 1.2, 0.9999999, "dense", 1.2, "exact", 0.0, "dense",
    ...                        radius_below=1.00001, radius_error=1e-5)
    >>> print(finite_trial_line(lc, 50))
    trials of 50 samples (dense trial map): ||Q_N (I - L_N SP_N)||_2 = 1.2, spectral radius
    0.9999999 (dense eigenvalues, accurate to 1e-05) -> convergence not certified (the radius
    is within its accuracy of 1)
    """
    if lc.method != "dense":  # O(N) operator: estimates and a bound; undecided says so
        return f"trials of {trial_length} samples (trial map as an operator): {lc.describe()}"
    fmt = criteria.format_criterion
    r, err = lc.spectral_radius, lc.radius_error
    value = "not computed" if r is None else fmt(r)
    if lc.radius_check == "structure" and r is None and lc.radius_at_least is not None:
        value, how = f">= {fmt(lc.radius_at_least)}", f"by structure: {lc.radius_note}"
    elif lc.radius_check == "structure":
        how = "exact by structure"
    elif lc.radius_check == "bound" and lc.radius_below is not None and err is None:
        how = f"Arnoldi estimate; proved < {fmt(lc.radius_below)}: {lc.radius_note}"
    elif lc.radius_check == "bound" and lc.radius_below is not None:
        how = (f"dense eigenvalues, whose accuracy decides nothing; proved < "
               f"{fmt(lc.radius_below)}: {lc.radius_note.split(';')[0]}")
    elif err is not None and err < 0.1:
        how = f"dense eigenvalues, accurate to {err:.1g}"
    else:
        how = "dense eigenvalues, whose accuracy is unknown for this non-normal map"
    if lc.converges is None:
        verdict = "convergence not certified (the radius is within its accuracy of 1)"
    elif lc.converges:
        verdict = "converges" + (", monotonically" if lc.monotonic else
                                 " (not monotonically: the norm exceeds 1, so the error can "
                                 "grow over the first trials)" if lc.monotonic is False else "")
    else:
        verdict = "DIVERGES" if r is not None and r > 1 else "DOES NOT CONVERGE"
        if lc.radius_check != "structure" and lc.radius_at_least is not None:
            verdict += f" (spectral radius shown >= {fmt(lc.radius_at_least)})"
    return (f"trials of {trial_length} samples (dense trial map): ||Q_N (I - L_N SP_N)||_2 = "
            f"{fmt(lc.norm)}, spectral radius {value} ({how}) -> {verdict}")


#: The note of a verdict on a model without ``--trial-length``: the criteria are conditions for
#: long trials; a short trial's map (edges of the preview and of the zero-phase Q) can diverge
#: while they hold.
FINITE_TRIAL_UNCHECKED = ("{name} is the long-trial condition: finite trials were not checked "
                          "(short ones can diverge where it holds); --trial-length N checks "
                          "trials of N samples")


def verdict(target, L, Q, criterion: str, trial_length: int | None) -> tuple[dict, list[str]]:
    """The verdict fields and text lines of ``design`` and ``check`` (one implementation).

    Parameters
    ----------
    target : StateSpaceModel or FRF
        The loop's ``SP`` (p x q): a model (criteria with the maximum verified between grid
        points, stability checked on loading) or a measured FRF (its frequencies only).
    L : PreviewFilter
        The learning filter (q x p).
    Q : ZeroPhaseFilter or None
        The robustness filter (``None``: ``Q = I``).
    criterion : str
        ``"E3"``, ``"E6"``, ``"E7"`` or ``"E8"`` (upper case).
    trial_length : int or None
        ``--trial-length`` [samples]: the finite-trial map is checked for trials of this length
        (models only); ``None``: not checked, and the fields and a ``note:`` line say so.

    Returns
    -------
    fields : dict
        JSON fields (``criterion*``, ``stability_checked``, ``finite_trial_checked``, with a
        trial length ``finite_trial_*`` and ``converges``).
    lines : list of str
        The text report's lines.

    Examples
    --------
    >>> from mimoilc import StateSpaceModel, design_zpetc
    >>> sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3)
    >>> out, lines = verdict(sp, design_zpetc(sp).filter, None, "E3", None)
    >>> out["criterion_holds"], out["finite_trial_checked"], "converges" in out
    (True, False, False)
    """
    if criterion == "E8" and Q is not None and not hasattr(Q, "scalar_response"):
        raise OptionError("E8 needs a scalar Q = q I; use E3 with a diagonal Q")
    if criterion in ("E6", "E7") and target.shape[0] != target.shape[1]:
        raise OptionError(f"{criterion} needs a square plant; use E3")
    require_criterion_applies(criterion, L)  # E6 only for a diagonal (multi-loop) L
    res = criteria.criterion(criterion, target, L, Q)
    out = {"criterion": res.name, "criterion_max": res.max, "criterion_worst_w": res.worst_w,
           "criterion_worst_hz": res.worst_hz, "criterion_holds": res.holds,
           "criterion_evaluated_on": res.evaluated_on, "criterion_n_freq": int(res.w.size)}
    lines = [res.describe()]
    if res.evaluated_on == "frf":  # measured data: stability is assumed, never shown
        out.update({"stability_checked": False, "assumes": FRF_ASSUMPTION})
        lines.append(f"note: {FRF_ASSUMPTION}")
    else:
        out["stability_checked"] = True  # SP is refused unless stable (require_stable)
    if trial_length is None:
        if res.evaluated_on != "frf":  # an FRF has no lifted trial map to check
            out["finite_trial_checked"] = False
            lines.append(f"note: {FINITE_TRIAL_UNCHECKED.format(name=res.name)}")
    else:
        if res.evaluated_on == "frf":
            raise OptionError("--trial-length needs a model (the lifted trial map), not an FRF")
        require_trial_memory(target, L, Q, trial_length)
        lc = criteria.lifted_convergence(target, L, Q, trial_length)
        out.update({"trial_length": trial_length, "finite_trial_checked": True,
                    "finite_trial_norm": lc.norm,
                    "finite_trial_spectral_radius": lc.spectral_radius,
                    "finite_trial_monotonic": lc.monotonic,
                    "finite_trial_converges": lc.converges, "converges": lc.converges})
        out.update({"finite_trial_method": lc.method, "finite_trial_norm_bound": lc.norm_bound,
                    "finite_trial_bound": lc.bound,
                    "finite_trial_radius_check": lc.radius_check,
                    "finite_trial_radius_below": lc.radius_below,
                    "finite_trial_radius_at_least": lc.radius_at_least,
                    "finite_trial_radius_note": lc.radius_note,
                    "finite_trial_radius_error": lc.radius_error})
        reasons = {"finite_trial_spectral_radius": lc.radius_note or "not computed",
                   "finite_trial_norm_bound": "no upper bound was found",
                   "finite_trial_radius_below": "no upper bound on the radius was shown",
                   "finite_trial_radius_at_least": "no lower bound on the radius was shown",
                   "finite_trial_radius_note": "nothing to note",
                   "finite_trial_radius_error": "no dense eigenvalues (structure, bound or "
                                                "estimate: finite_trial_radius_check)"}
        out.update({f"{k}_reason": why for k, why in reasons.items() if out.get(k, 0) is None})
        lines.append(finite_trial_line(lc, trial_length))
    return out, lines
