"""Checks shared by ``design`` and ``check``: the memory of the finite-trial check, one value
per reported zero, the sampling time of an FRF file, what a verdict on an FRF assumes, and the
zero and running-sum fields of a design's report."""

from __future__ import annotations

import numpy as np

from mimoilc import _validate

# the memory estimate of the finite-trial check lives with the check (re-exported here)
from mimoilc.analysis.finite_trial import finite_trial_bytes, require_trial_memory
from mimoilc.errors import OptionError

__all__ = ["finite_trial_bytes", "require_trial_memory", "one_value_per_zero",
           "frf_sampling_time", "FRF_ASSUMPTION", "NOISE_GAIN_SAMPLES"]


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
