"""What ``design``/``check`` print: numbers with the digits that matter, one value per zero, the
running-sum noise gain for the user's trial length, reasons for JSON nulls, FRF verdicts that
say what they assume, ``--ts`` for FRF files without one."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mimoilc import FRF, PreviewFilter, StateSpaceModel, robust_criterion
from mimoilc.cli import main


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def strict_json(text):
    def bad(c):
        raise AssertionError(f"invalid JSON constant {c}")

    return json.loads(text, parse_constant=bad)


def _save(path, g):
    np.savez(path, A=g.A, B=g.B, C=g.C, D=g.D, Ts=g.Ts)
    return path


# ----------------------------------------------------------------------- item 7: noise gain
def test_running_sum_noise_gain_uses_the_trial_length(tmp_path, capsys):
    g = _save(tmp_path / "int.npz", StateSpaceModel.from_zpk([1.0], [0.5, 0.2], 1.0, 1e-3))
    common = ("design", g, "--method", "multiloop-zpetc", "--q-order", "2", "--q-cutoff", "0.5")
    code, out, err = run(capsys, *common, "--trial-length", "400")
    assert code == 0, err
    line = next(x for x in out.splitlines() if x.startswith("integral action"))
    assert "by 20 at the end of a 400-sample trial" in line  # sqrt(400), one running sum
    code, out, err = run(capsys, *common, "--trial-length", "400", "--json")
    d = strict_json(out)
    assert d["integrator_noise_gain_samples"] == 400
    assert d["integrator_noise_gain"] == pytest.approx(np.sqrt(400))
    code, out, err = run(capsys, *common)  # no trial length: quoted for 1000 samples, said so
    line = next(x for x in out.splitlines() if x.startswith("integral action"))
    assert "1000-sample trial" in line and "--trial-length" in line


# ----------------------------------------------------------------------- item 8: one value
@pytest.mark.parametrize("method", ["multiloop-zpetc", "mimo-zpetc"])
def test_each_zero_is_reported_with_one_value(tmp_path, capsys, method):
    g = StateSpaceModel.from_zpk([-1.0, 0.3], [0.5, 0.2, 0.6], 1.0, 1e-3)
    code, out, err = run(capsys, "design", _save(tmp_path / "g.npz", g), "--method", method,
                         "--json", "--allow-nonconvergent")
    assert code == 0, err
    d = strict_json(out)
    reported = []

    def collect(x, key=None):
        if isinstance(x, dict):
            for k, v in x.items():
                collect(v, k)
        elif isinstance(x, list) and key in ("zeros", "stable", "unstable_zeros") and x and \
                all(isinstance(v, list) and len(v) == 2 for v in x):
            reported.extend(complex(*v) for v in x)
        elif isinstance(x, list):
            for v in x:
                collect(v, key)

    collect(d)
    near_minus_one = {z for z in reported if abs(z + 1) < 1e-6}
    assert len(near_minus_one) == 1, reported  # the zero at -1 printed once, one value
    assert abs(next(iter(near_minus_one)) + 1) < 1e-9


# ----------------------------------------------------------------------- item 9: digits
def test_robust_describe_prints_the_digits_that_matter():
    # |1 - L G| + |L| K std = 0.5 + 0.5 * 3 * s = 0.9999996 for s = 0.99999920 / 3
    s = (0.9999996 - 0.5) / 1.5
    frf = FRF([0.1, 0.2], [1.0, 1.0], 1e-3, data_std=[s, s])
    L = PreviewFilter(StateSpaceModel.gain(0.5, 1e-3), 0)
    r = robust_criterion(frf, L, K=3.0)
    assert r.robust.max == pytest.approx(0.9999996, abs=1e-12)
    text = r.describe()
    assert "bound 0.9999996 " in text and "bound 1 " not in text
    assert "holds for every plant in the box" in text


# ----------------------------------------------------------------------- items 4 and 10: FRFs
@pytest.fixture
def frf_and_law(tmp_path, capsys):
    g = StateSpaceModel(np.diag([0.5, 0.3]), np.eye(2), np.eye(2), np.zeros((2, 2)), 1e-3)
    plant = _save(tmp_path / "g.npz", g)
    law = tmp_path / "L.npz"
    assert main(["design", str(plant), "--method", "mimo-zpetc", "--save", str(law)]) == 0
    capsys.readouterr()
    w = np.linspace(0.01, 3.1, 50)
    from mimoilc.ident import write_frf

    write_frf(tmp_path / "f.csv", FRF(w, g.freqresp(w), g.Ts))
    text = (tmp_path / "f.csv").read_text().splitlines()
    assert text[0].startswith("# Ts")
    (tmp_path / "nots.csv").write_text("\n".join(text[1:]) + "\n")
    return tmp_path, plant, law


def test_check_on_an_frf_says_it_assumes_stability(frf_and_law, capsys):
    d, plant, law = frf_and_law
    code, out, err = run(capsys, "check", d / "f.csv", "--filter", law)
    assert code == 0, err
    assert "cannot show stability" in out and "only if the measured loop" in out
    verdicts = [x for x in out.splitlines() if not x.startswith("note:")]
    assert not any("converge" in x or "stable" in x for x in verdicts), verdicts
    code, out, err = run(capsys, "check", d / "f.csv", "--filter", law, "--json")
    res = strict_json(out)
    assert res["stability_checked"] is False and "only if the measured loop" in res["assumes"]
    assert "converges" not in res
    code, out, err = run(capsys, "check", plant, "--filter", law, "--json")
    res = strict_json(out)
    assert res["stability_checked"] is True and "assumes" not in res


def test_check_csv_without_ts_takes_ts_from_the_command_line(frf_and_law, capsys):
    d, plant, law = frf_and_law
    code, out, err = run(capsys, "check", d / "nots.csv", "--filter", law)
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert "no sampling time" in err and "--ts" in err
    code, out, err = run(capsys, "check", d / "nots.csv", "--filter", law, "--ts", "1e-3",
                         "--json")
    assert code == 0, err
    with_ts = strict_json(out)
    code, out, err = run(capsys, "check", d / "f.csv", "--filter", law, "--json")
    reference = strict_json(out)  # the same data with its '# Ts' line: the same verdict
    assert with_ts["criterion_max"] == pytest.approx(reference["criterion_max"], rel=1e-12)
    assert with_ts["Ts"] == reference["Ts"] == 1e-3
    for argv, phrase in (((d / "f.csv", "--ts", "2e-3"), "--ts gives 0.002"),
                         ((d / "nots.csv", "--ts", "-1"), "--ts must be > 0"),
                         ((plant, "--ts", "1e-3"), "holds a model")):
        code, out, err = run(capsys, "check", argv[0], "--filter", law, *argv[1:])
        assert code == 2 and out == "" and phrase in err and len(err.strip().splitlines()) == 1


def test_check_of_several_frfs_takes_ts_and_says_what_it_assumes(frf_and_law, capsys):
    """``check F1 F2 ...`` (the worst case over FRFs) honours ``--ts`` like the one-file check
    and carries the same stability note (it used to ignore --ts without a word)."""
    d, plant, law = frf_and_law
    code, out, err = run(capsys, "check", d / "nots.csv", d / "f.csv", "--filter", law)
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert "nots.csv" in err and "no sampling time" in err
    code, out, err = run(capsys, "check", d / "nots.csv", d / "f.csv", "--filter", law,
                         "--ts", "1e-3", "--json")
    assert code == 0, err
    res = strict_json(out)
    assert res["stability_checked"] is False and "only if the measured loop" in res["assumes"]
    maxima = [f["nominal_max"] for f in res["frfs"]]
    assert maxima[0] == pytest.approx(maxima[1], rel=1e-12)  # the same data, Ts from --ts
    code, out, err = run(capsys, "check", d / "f.csv", d / "f.csv", "--filter", law)
    assert code == 0 and "note: an FRF cannot show stability" in out
    code, out, err = run(capsys, "check", plant, d / "f.csv", "--filter", law)
    assert code == 2 and "holds a model" in err and len(err.strip().splitlines()) == 1


# ----------------------------------------------------------------------- item 3: null reasons
def _nulls_have_reasons(obj, path="$"):
    """Every null reached from a dict field has a ``<field>_reason`` sibling (a string)."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            if k.endswith("_reason"):
                continue
            if _holds_null(v):
                assert isinstance(obj.get(f"{k}_reason"), str), f"{path}.{k}: null, no reason"
            _nulls_have_reasons(v, f"{path}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            _nulls_have_reasons(v, f"{path}[{i}]")


def _holds_null(v):
    if v is None:
        return True
    return isinstance(v, list) and any(_holds_null(x) for x in v if not isinstance(x, dict))


@pytest.mark.parametrize("value, kind", [
    (float("nan"), "NaN"), (float("inf"), "+inf"), (-np.inf, "-inf"),
    (np.array([1.0, np.nan, 3.0]), "1 of 3 entries"), (np.array([[1.0, np.inf], [0, 0]]), "+inf"),
    (complex(np.nan, 1.0), "NaN"), ([1.0, float("-inf")], "-inf"),
])
def test_jsonable_nulls_carry_a_reason(value, kind):
    from mimoilc.core.result import jsonable

    obj = {"x": value, "nested": {"y": value, "ok": 1.0}, "items": [{"z": value}]}
    text = json.dumps(jsonable(obj), allow_nan=False)  # valid JSON, no NaN
    back = strict_json(text)
    _nulls_have_reasons(back)
    assert kind in back["x_reason"] and kind in back["nested"]["y_reason"]
    assert kind in back["items"][0]["z_reason"]
    assert "ok_reason" not in back["nested"]  # finite values get no reason


def test_a_callers_reason_is_kept():
    from mimoilc.core.result import jsonable

    d = jsonable({"e3": float("inf"), "e3_reason": "L SP has a pole on the unit circle"})
    assert d == {"e3": None, "e3_reason": "L SP has a pole on the unit circle"}
    assert jsonable({"a": 1.0, "b": [1.0, 2.0]}) == {"a": 1.0, "b": [1.0, 2.0]}


# ----------------------------------------------------------------------- hostile inputs
@pytest.mark.parametrize("argv, phrase", [
    (("zeros", "EMPTY"), "the system is empty (D is 0 x 0)"),
    (("design", "EMPTY", "--method", "mimo-zpetc"), "the system is empty"),
    (("design", "PLANT", "--method", "mimo-zpetc", "--q-order", "100000", "--q-cutoff", "1"),
     "--q-order must be <= 20"),
    (("design", "PLANT", "--method", "mimo-zpetc", "--q-order", "50", "--q-tune"),
     "--q-order must be <= 20"),
])
def test_hostile_inputs_are_one_line_errors(tmp_path, capsys, argv, phrase):
    np.savez(tmp_path / "empty.npz", A=np.zeros((0, 0)), B=np.zeros((0, 0)), C=np.zeros((0, 0)),
             D=np.zeros((0, 0)), Ts=1e-3)
    plant = _save(tmp_path / "g.npz", StateSpaceModel([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1e-3))
    names = {"EMPTY": tmp_path / "empty.npz", "PLANT": plant}
    code, out, err = run(capsys, *[names.get(a, a) for a in argv])
    assert code == 2 and out == "", err
    assert len(err.strip().splitlines()) == 1 and phrase in err, err


def test_device_and_mismatched_law_are_named(tmp_path, capsys):
    code, out, err = run(capsys, "zeros", "/dev/null")
    assert code == 2 and "not a regular file" in err and "no such file" not in err
    big = _save(tmp_path / "g2.npz", StateSpaceModel(np.diag([0.5, 0.3]), np.eye(2), np.eye(2),
                                                     np.zeros((2, 2)), 1e-3))
    small = _save(tmp_path / "g1.npz", StateSpaceModel([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1e-3))
    law = tmp_path / "L.npz"
    assert main(["design", str(big), "--method", "mimo-zpetc", "--save", str(law)]) == 0
    capsys.readouterr()
    code, out, err = run(capsys, "check", small, "--filter", law)
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert "L is 2 x 2" in err and "needs a 1 x 1 L" in err


def test_design_result_as_dict_gives_each_null_its_reason():
    """``DesignResult.as_dict`` (used by every design's JSON) puts a reason beside every null,
    as ``jsonable`` does; it used to drop non-finite fields to null silently."""
    import dataclasses

    from mimoilc.core.result import DesignResult

    @dataclasses.dataclass(frozen=True)
    class R(DesignResult):
        x: float
        y: object

    d = R(float("nan"), np.array([1.0, np.inf])).as_dict()
    strict_json(json.dumps(d, allow_nan=False))
    assert d["x"] is None and "NaN" in d["x_reason"]
    assert d["y"] == [1.0, None] and "inf" in d["y_reason"]
