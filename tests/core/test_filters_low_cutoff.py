"""A Butterworth Q whose cut-off is too low for double precision is refused, not evaluated.

At ``1e-9`` rad/sample the second-order sections' poles round onto ``z = 1``: ``|q_c|^2`` at
DC computed as ``inf`` and E3 was then blamed on "a pole of SP or L on the unit circle". The
filter is refused when its DC gain is off 1 by more than 1e-6 (about 1e-5 rad/sample); above
that its gain agrees with the closed form :func:`butterworth_gain` (independent of the
sections).
"""

from __future__ import annotations

import numpy as np
import pytest

from mimoilc.cli import main
from mimoilc.core.filters import ZeroPhaseFilter, butterworth_gain
from mimoilc.errors import OptionError


@pytest.mark.parametrize("order", [1, 2, 4, 8])
def test_representable_low_cutoffs_match_the_closed_form(order):
    for wc in (1e-4, 3e-4, 1e-3):
        q = ZeroPhaseFilter.butterworth(order, wc, 1, 1e-3)
        w = np.array([0.0, 0.5 * wc, wc, 2 * wc])
        np.testing.assert_allclose(q.scalar_response(w), butterworth_gain(order, wc, w),
                                   rtol=1e-6, atol=1e-12)


@pytest.mark.parametrize("order", [2, 3, 6])
def test_too_low_cutoff_is_refused(order):
    with pytest.raises(OptionError, match="too low for a Butterworth Q"):
        ZeroPhaseFilter.butterworth(order, 1e-9, 2, 1e-3)


def test_cli_refuses_it_in_one_line(tmp_path, capsys):
    plant = tmp_path / "sp.npz"
    np.savez(plant, A=[[0.5]], B=[[1.0]], C=[[0.5]], D=[[0.0]], Ts=1e-3)
    code = main(["design", str(plant), "--method", "mimo-zpetc", "--q-order", "2",
                 "--q-cutoff", "1e-9"])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith("mimoilc: error: cut-off 1e-09 rad/sample is too low")
    assert "warning" not in err
