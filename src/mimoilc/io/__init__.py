"""Plant, filter and FRF files (``.npz``, MATLAB ``.mat``, ``.json``, FRFs also ``.csv``).

The package has three modules, by concept: :mod:`mimoilc.io.fields` (named fields of a file,
typed access, atomic writing), :mod:`mimoilc.io.models` (PLANT and FILTER files) and
:mod:`mimoilc.io.frf` (FRF files); every name is importable from ``mimoilc.io``.

PLANT file
    Either ``A, B, C, D, Ts``: the system the learning filter inverts (usually ``SP``);
    or a plant and a controller, ``P_A, P_B, P_C, P_D, C_A, C_B, C_C, C_D, Ts``: the loop is
    closed here (:func:`mimoilc.core.closedloop.closed_loop`) and its ``SP`` is returned.
    ``.mat`` files saved from MATLAB with ``save('plant.mat', 'A', 'B', 'C', 'D', 'Ts')`` work
    as they are. A static part may be given with an empty ``A``.
FILTER file
    ``A, B, C, D, Ts, preview`` with ``L(z) = z^preview (C (zI - A)^-1 B + D)``.
FRF file (measured frequency response)
    ``Ts``, a grid ``w`` [rad/sample] or ``freq_hz`` [Hz], and the data either as complex
    ``data`` shaped ``(n_freq, p, q)`` or as ``data_re`` and ``data_im`` (for ``.json`` and for
    tools that do not store complex arrays).
"""

from mimoilc.io.fields import (
    UnknownFieldWarning,
    load_fields,
    prepare_output_dir,
    save_fields,
    text_field,
    warn_unknown_fields,
)
from mimoilc.io.frf import FRF_FIELDS, is_frf_file, load_frf, read_frf
from mimoilc.io.models import (
    FILTER_FIELDS,
    PLANT_FIELDS,
    filter_from_fields,
    load_filter,
    load_loop,
    load_plant,
    save_filter,
)

__all__ = ["read_frf", "load_fields", "load_plant", "load_loop", "load_filter", "save_filter",
           "load_frf", "is_frf_file", "prepare_output_dir", "filter_from_fields", "save_fields",
           "text_field", "warn_unknown_fields", "UnknownFieldWarning", "PLANT_FIELDS",
           "FRF_FIELDS", "FILTER_FIELDS"]
