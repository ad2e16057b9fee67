"""Fit configurations that used to be accepted wrongly (issue 7): each must end in one line naming the field
and the file (exit status 2), or, where the model cannot be evaluated, in a fit that says why and is never
reported as converged.

The data are the model's own (annular R = 20 d, A = 0.4, alpha = 0.5), so a good configuration fits them.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import ngflow
from ngflow.analysis.calibration import model as calibration_model
from ngflow.analysis.calibration import fit, load_fit_config, predict_profile
from ngflow.cli import main
from ngflow.errors import ConvergenceError, InputError
from ngflow.io.datasets import ProfileDataset

TRUE = dataclasses.replace(ngflow.get_material("kk2012-disks"), A=0.4, alpha=0.5)
HEAD = 'material = "kk2012-disks"\nparameters = ["A"]\n'
OPTIONS = "[options]\npoints = 200\nlocal_fit = false\nprogress = false\n"
ENTRY = '[[dataset]]\npath = "ann.toml"\n'


@pytest.fixture
def folder(tmp_path):
    """``ann.csv`` + ``ann.toml`` (model data) and ``chute.csv`` in a fresh folder."""
    x = np.linspace(20.5, 38.0, 15)
    ds = ProfileDataset(name="ann", geometry="annular", parameters={"radius": 20.0, "wall_speed": 1.0}, x=x,
                        velocity=np.ones_like(x), velocity_unit="wall")
    v, _, _ = predict_profile(ds, TRUE, points=200)
    rows = "\n".join(f"{a!r},{b!r}" for a, b in zip(x.tolist(), v.tolist()))
    (tmp_path / "ann.csv").write_text("# model data, A = 0.4, alpha = 0.5\nx,v\n" + rows + "\n")
    (tmp_path / "ann.toml").write_text('file = "ann.csv"\n[geometry]\ntype = "annular"\nradius = 20\n'
                                       'wall_speed = 1.0\n[velocity]\nunit = "wall"\n')
    xc = np.linspace(-9.0, 9.0, 7)
    (tmp_path / "chute.csv").write_text("x,v\n" + "\n".join(f"{a!r},1.0" for a in xc.tolist()) + "\n")
    return tmp_path


def _config(folder, body: str, name: str = "fit.toml"):
    path = folder / name
    path.write_text(body)
    return path


def _fails_with(capsys, path, *needles):
    """``ngflow fit PATH`` exits 2 with one line that contains every needle (and the file's name)."""
    code = main(["fit", str(path), "--out", str(path.parent / "out"), "--no-plots", "--no-progress"])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("ngflow: error: "), err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    assert not (path.parent / "out").exists()
    return lines[0]


# -- tracebacks before: a value of the wrong TOML type ------------------------------------------------------
@pytest.mark.parametrize("entry, needles", [
    ('[dataset.position]\nunit = ["d"]\n', ["position.unit must be 'd', 'R', 'H', 'W'", "got ['d']"]),
    ("geometry = 5\n", ["geometry must be a table", "got int 5"]),
    ("position = 5\n", ["position must be a table", "got int 5"]),
    ('geometry = "annular"\n', ["geometry must be a table", "'annular'"]),
    ('columns = ["r", "v"]\n', ["columns must be a table", "['r', 'v']"]),
    ('dimension = "3d"\n', ["dimension must be an integer in [2, 3]", "got '3d'"]),
    ("dimension = 2.5\n", ["dimension must be an integer in [2, 3]", "got 2.5"]),
    ('[dataset.walls]\ndriven = "sticky"\n', ["walls.driven must be", "'sticky'"]),
    ("[dataset.walls]\ndriven = -1.0\n", ["walls.driven must be", "must be >= 0, got -1"]),
    ("[dataset.velocity]\nunit = 5\n", ["velocity.unit must be 'model'", "got 5"]),
    ("file = 5\n", ["file must be a file name (a string), got 5"]),
    ("[dataset.columns]\nposition = 1\n", ["columns.position must be the name of a CSV column"]),
])
def test_bad_dataset_entries_name_the_field_and_the_file(folder, capsys, entry, needles):
    path = _config(folder, HEAD + OPTIONS + ENTRY + entry)
    line = _fails_with(capsys, path, "fit.toml: dataset 1 (path = 'ann.toml' and the keys given here)", *needles)
    assert "Traceback" not in line


@pytest.mark.parametrize("body, needles", [
    ("dataset = [1]\n", ["fit.toml: dataset 1 must be a table", "got 1"]),
    ('dataset = ["ann.toml"]\n', ["fit.toml: dataset 1 must be a table", """[[dataset]] path = "ann.toml\""""]),
    ("dataset = 5\n", ["fit.toml: the fit configuration needs at least one [[dataset]] table, got 5"]),
    ("options = 3\n" + ENTRY, ["fit.toml: options must be a table"]),
])
def test_bad_dataset_lists_name_the_file(folder, capsys, body, needles):
    _fails_with(capsys, _config(folder, HEAD + body), *needles)


# -- values misread before: booleans and integers of the wrong type ---------------------------------------
@pytest.mark.parametrize("option, needles", [
    ('absolute_sigma = "false"', ["fit.toml: absolute_sigma must be true or false", "got 'false'"]),
    ('local_fit = "no"', ["fit.toml: local_fit must be true or false", "got 'no'"]),
    ("progress = 1", ["fit.toml: progress must be true or false", "got 1"]),
    ("starts = 2.0", ["fit.toml: starts must be an integer >= 1", "got 2.0"]),
    ("max_nfev = true", ["fit.toml: max_nfev must be an integer >= 1", "got True"]),
    ('local_parameters = "mu_s"', ["fit.toml: local_parameters must be a list"]),
])
def test_options_must_have_their_toml_types(folder, capsys, option, needles):
    body = HEAD + "[options]\npoints = 200\n" + option + "\n" + ENTRY
    _fails_with(capsys, _config(folder, body), *needles)


def test_booleans_given_as_booleans_are_obeyed(folder):
    """local_fit = false skips the local law; absolute_sigma = true leaves the covariance unscaled by s**2
    (alpha is held at 0.6 while the data were made with 0.5, so s**2 is far from 1)."""
    body = HEAD + "[options]\npoints = 200\nlocal_fit = false\nprogress = false\nabsolute_sigma = {}\n" + ENTRY
    scaled = fit(**load_fit_config(_config(folder, body.format("false"))))
    absolute = fit(**load_fit_config(_config(folder, body.format("true"))))
    assert scaled.success and absolute.success and scaled.local is None and absolute.local is None
    s2 = scaled.residual_variance
    assert not 0.5 < s2 < 2.0
    assert absolute.parameters["A"].value == pytest.approx(scaled.parameters["A"].value, rel=1e-12)
    assert absolute.parameters["A"].stderr == pytest.approx(scaled.parameters["A"].stderr / s2 ** 0.5, rel=1e-9)


# -- unreadable text ---------------------------------------------------------------------------------------
def test_invalid_utf8_in_the_config_names_the_file_and_the_line(folder, capsys):
    path = folder / "fit.toml"
    path.write_bytes((HEAD + "# caf").encode() + b"\xe9\n" + (OPTIONS + ENTRY).encode())
    _fails_with(capsys, path, "fit.toml: line 3 is not valid UTF-8 text (byte 0xe9)")


def test_invalid_utf8_in_a_csv_comment_names_the_csv(folder, capsys):
    text = (folder / "ann.csv").read_bytes()
    (folder / "ann.csv").write_bytes(b"# measured by J\xf6rg\n" + text)
    _fails_with(capsys, _config(folder, HEAD + OPTIONS + ENTRY), "ann.csv: line 1 is not valid UTF-8 text")


def test_a_csv_with_a_byte_order_mark_reads_its_first_column(folder):
    text = (folder / "ann.csv").read_text()
    (folder / "ann.csv").write_text("\ufeff" + text.split("\n", 1)[1], encoding="utf-8")  # BOM, then "x,v"
    kw = load_fit_config(_config(folder, HEAD + OPTIONS + ENTRY))
    ds = kw["datasets"][0]
    assert ds.x[0] == pytest.approx(20.5) and ds.x.size == 15


def test_a_toml_file_with_a_byte_order_mark_is_read(folder):
    path = folder / "fit.toml"
    path.write_text("\ufeff" + HEAD + OPTIONS + ENTRY, encoding="utf-8")
    assert load_fit_config(path)["parameters"] == ["A"]


# -- fits with no model ------------------------------------------------------------------------------------
def test_a_chute_below_its_flow_threshold_is_refused_before_fitting(folder, capsys):
    entry = ('[[dataset]]\nfile = "chute.csv"\n[dataset.geometry]\ntype = "chute"\nwidth = 20\n'
             "weight = 0.02\n")
    line = _fails_with(capsys, _config(folder, HEAD + OPTIONS + entry),
                       "cannot be evaluated at the starting parameters", "dataset chute", "chute.csv")
    # refused by the case itself, or solved as a static case (no flow): either way the reason is given
    assert any(why in line for why in ("the chute would not flow", "static", "no flow")), line
    assert "converged" not in line


def _static(result_of):
    """A solver standing in for one that returns a static case as a success with zero velocity."""
    def solve(case, **kw):
        res = result_of(case, **kw)
        return dataclasses.replace(res, velocity=np.zeros_like(res.velocity), success=True)
    return solve


def test_a_static_model_is_refused_rather_than_fitted(folder, monkeypatch):
    kw = load_fit_config(_config(folder, HEAD + OPTIONS + ENTRY))
    monkeypatch.setattr(calibration_model, "solve", _static(calibration_model.solve))
    with pytest.raises(InputError, match=r"dataset ann \(.*ann.csv\): the model is static for these parameters"):
        fit(**kw)


def test_a_model_that_fails_during_the_fit_is_not_reported_as_converged(folder, monkeypatch, capsys):
    """The first solve (the check at the start) works, every later one fails: the result says why."""
    path = _config(folder, HEAD + OPTIONS + ENTRY)
    real = calibration_model.solve
    calls = []

    def flaky(case, **kw):
        calls.append(1)
        res = real(case, **kw)
        return res if len(calls) == 1 else dataclasses.replace(res, success=False, message="no convergence: test")

    monkeypatch.setattr(calibration_model, "solve", flaky)
    res = fit(**load_fit_config(path))
    assert not res.success
    assert "cannot be evaluated at the result: dataset ann" in res.message and "no convergence: test" in res.message
    assert "NOT converged" in res.summary().splitlines()[0]
    with pytest.raises(ConvergenceError, match="cannot be evaluated at the result"):
        res.raise_for_status()
    calls.clear()
    code = main(["fit", str(path), "--out", str(folder / "out"), "--no-plots", "--no-progress"])
    assert code == 1
    report = json.loads((folder / "out" / "report.json").read_text())
    assert report["success"] is False and "cannot be evaluated" in report["message"]
    capsys.readouterr()


def test_the_local_law_comparison_fails_alone_when_only_it_is_static(folder, monkeypatch):
    """The nonlocal fit is unaffected; the local law's comparison is reported as failed, with the reason."""
    kw = load_fit_config(_config(folder, HEAD + "[options]\npoints = 200\nprogress = false\n" + ENTRY))
    local = ngflow.solvers.METHODS["local-1d"]
    monkeypatch.setitem(ngflow.solvers.METHODS, "local-1d", _static(local))
    res = fit(**kw)
    assert res.success and res.parameters["A"].determined
    assert res.local is not None and not res.local.success
    assert "not fitted" in res.local.message and "static" in res.local.message
