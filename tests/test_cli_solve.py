"""`ngflow solve`: summary, JSON schema, CSV, and one-line errors with status 2."""

import json
import subprocess
import sys

import numpy as np
import pytest

import ngflow
from ngflow.cli import main

PROFILE_KEYS = ["x", "velocity", "mu", "pressure", "fluidity", "local_fluidity", "shear_rate", "inertial_number"]


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_json_object_has_the_documented_schema_and_matches_the_library(capsys):
    code, out, err = run(capsys, "solve", "annular", "--radius", "50", "--wall-speed", "2.5", "--json", "--points", "800")
    assert code == 0 and err == ""
    doc = json.loads(out)
    assert doc["geometry"] == "annular" and doc["success"] is True and isinstance(doc["message"], str)
    assert set(doc["scalars"]) == {"mu_wall", "wall_shear_stress", "center_velocity"}
    assert doc["scalars"]["center_velocity"] is None
    assert list(doc["profile"]) == PROFILE_KEYS
    assert doc["material"]["mu_s"] == 0.26 and doc["material"]["name"] == "kk2012-disks"
    lib = ngflow.solve(ngflow.AnnularShear(radius=50, wall_speed=2.5), points=800)
    assert doc["scalars"]["mu_wall"] == lib.scalars["mu_wall"]
    np.testing.assert_array_equal(doc["profile"]["velocity"], lib.velocity)
    assert doc["profile"]["x"][0] == 50 and doc["profile"]["x"][-1] == 100


def test_chute_json_reports_centre_velocity_over_the_full_width(capsys):
    code, out, _ = run(capsys, "solve", "chute", "--width", "40", "--weight", "0.02", "--json")
    doc = json.loads(out)
    assert code == 0
    x = np.array(doc["profile"]["x"])
    assert x[0] == -20 and x[-1] == 20
    assert doc["scalars"]["center_velocity"] == pytest.approx(max(doc["profile"]["velocity"]))


def test_summary_and_csv(capsys, tmp_path):
    path = tmp_path / "planar.csv"
    code, out, _ = run(capsys, "solve", "planar", "--height", "40", "--weight", "0.04", "--wall-speed", "2.5",
                       "--csv", str(path))
    assert code == 0
    assert "mu at the wall" in out and "converged" in out and str(path) in out
    data = np.genfromtxt([l for l in path.read_text().splitlines() if not l.startswith("#")], delimiter=",", names=True)
    assert list(data.dtype.names) == PROFILE_KEYS
    lib = ngflow.solve(ngflow.PlanarShear(height=40, weight=0.04, wall_speed=2.5))
    np.testing.assert_allclose(data["velocity"], lib.velocity, rtol=1e-15)
    header = path.read_text().splitlines()[:5]
    assert header[0].startswith("# ngflow steady solution: planar") and "units" in header[4]


@pytest.mark.parametrize("argv, words", [
    (["solve", "annular", "--radius", "-1", "--wall-speed", "1"], "radius must be in [1, 100000]"),
    (["solve", "annular", "--radius", "nan", "--wall-speed", "1"], "radius must be a finite"),
    (["solve", "annular", "--radius", "50"], "one of the arguments --wall-speed --wall-stress is required"),
    (["solve", "annular", "--radius", "50", "--wall-speed", "1", "--wall-stress", "1"], "not allowed with"),
    (["solve", "annular", "--radius", "50", "--wall-stress", "-0.1"], "wall_stress must be in [0, 10000]"),
    (["solve", "planar", "--height", "40", "--weight", "-1", "--wall-speed", "1"], "weight must be in [0, 1]"),
    (["solve", "chute", "--width", "40", "--weight", "0"], "weight must be in (0, 1]"),
    (["solve", "chute", "--width", "40", "--weight", "abc"], "invalid float value"),
    (["solve", "annular", "--radius", "50", "--wall-speed", "1", "--material", "sand"], "invalid choice"),
    (["solve", "annular", "--radius", "50", "--wall-speed", "1", "--points", "2"], "points must be"),
    (["solve", "torus"], "invalid choice"),
    (["solve", "annular", "--radius", "50", "--wall-speed", "1", "--csv", "/no/such/dir/x.csv"], "no such folder"),
])
def test_bad_input_exits_2_with_one_line(capsys, argv, words):
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(argv))
    out, err = capsys.readouterr()
    assert exc.value.code == 2
    assert len(err.strip().splitlines()) == 1 and words in err and "Traceback" not in err


def test_console_script_exits_2_without_traceback():
    proc = subprocess.run([sys.executable, "-m", "ngflow", "solve", "annular", "--radius", "0", "--wall-speed", "1"],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip() == "ngflow: error: radius must be in [1, 100000], got 0"


def test_every_command_has_help(capsys):
    for argv in (["--help"], ["solve", "--help"], ["solve", "annular", "--help"], ["solve", "planar", "--help"],
                 ["solve", "chute", "--help"]):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 0
        assert "usage: ngflow" in capsys.readouterr().out


def test_summary_says_when_the_drive_is_in_the_rate_independent_regime(capsys):
    code, out, _ = run(capsys, "solve", "annular", "--radius", "50", "--wall-speed", "1e-8", "--points", "800")
    assert code == 0 and "converged" in out and "rate-independent regime" in out
    code, out, _ = run(capsys, "solve", "annular", "--radius", "50", "--wall-speed", "2.5", "--points", "800")
    assert "rate-independent" not in out


# -- issue 7: outputs whole, failed solves, bad numbers; issue 8: start-up; geometries from the registry --------

def test_csv_onto_a_folder_names_the_users_path_and_leaves_nothing(capsys, tmp_path):
    (tmp_path / "d" / "existing").mkdir(parents=True)
    target = tmp_path / "d" / "existing"
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(["solve", "annular", "--radius", "50", "--wall-speed", "1", "--points", "200",
                               "--csv", str(target)]))
    err = capsys.readouterr().err
    assert exc.value.code == 2
    assert err == f"ngflow: error: is a folder, not a file: {target}\n"
    assert sorted(p.name for p in (tmp_path / "d").iterdir()) == ["existing"]   # no .tmp-* file
    assert list(target.iterdir()) == []


@pytest.fixture
def failing_solve(monkeypatch):
    """The solver stops after one drive iterate: a non-converged result with plausible fields."""
    import ngflow.solvers

    real = ngflow.solvers.solve
    monkeypatch.setattr(ngflow.solvers, "solve", lambda case, **kw: real(case, maxiter=1, **kw))


def test_failed_solve_writes_no_csv_unless_asked(capsys, tmp_path, failing_solve):
    path = tmp_path / "f.csv"
    argv = ["solve", "annular", "--radius", "50", "--wall-speed", "2.5", "--points", "200", "--csv", str(path)]
    code, out, err = run(capsys, *argv)
    assert code == 1 and err == ""
    assert "FAILED: no convergence" in out and f"no profile written to {path}" in out and "--write-failed" in out
    assert "mu at the wall" not in out            # the last iterate's numbers are not a solution
    assert list(tmp_path.iterdir()) == []
    code, out, err = run(capsys, *argv, "--write-failed")
    assert code == 1 and f"profile written to {path} (not a solution" in out
    lines = path.read_text().splitlines()
    assert lines[2].startswith("# success: False; no convergence")
    assert len([ln for ln in lines if not ln.startswith("#")]) == 201


def test_failed_solve_json_still_says_so(capsys, failing_solve):
    code, out, _ = run(capsys, "solve", "annular", "--radius", "50", "--wall-speed", "2.5", "--points", "200",
                       "--json")
    doc = json.loads(out)
    assert code == 1 and doc["success"] is False and "no convergence" in doc["message"]


@pytest.mark.parametrize("value, words", [
    ("2.5", "got '2.5'"), ("1e3", "got '1e3'"), ("abc", "got 'abc'"), ("nan", "got 'nan'"), ("", "got ''"),
    ("99999999999", "got 99999999999"), ("-3", "got -3"), ("0", "got 0"), ("200001", "got 200001"),
    ("9" * 5000, "must be an integer in [5, 200000]"),
])
def test_points_must_be_a_sane_integer(capsys, value, words):
    with pytest.raises(SystemExit) as exc:
        main(["solve", "annular", "--radius", "50", "--wall-speed", "1", "--points", value])
    err = capsys.readouterr().err
    assert exc.value.code == 2
    assert err.count("\n") == 1 and "argument --points: points must be an integer in [5, 200000]" in err
    assert words in err and "Traceback" not in err


@pytest.mark.parametrize("argv, words", [
    (["annular", "--radius", "inf", "--wall-speed", "1"], "radius must be a finite"),
    (["annular", "--radius", "50", "--wall-speed", "nan"], "wall_speed must be a finite"),
    (["annular", "--radius", "50", "--wall-stress", "inf"], "wall_stress must be a finite"),
    (["planar", "--height", "nan", "--wall-speed", "1"], "height must be a finite"),
    (["chute", "--width", "40", "--weight", "nan"], "weight must be a finite"),
    (["chute", "--width", "40", "--weight", "0.02", "--wall-speed", "1"], "unrecognized arguments: --wall-speed"),
    (["stress-field"], "invalid choice: 'stress-field'"),
])
def test_non_finite_and_misplaced_values_are_one_line(capsys, argv, words):
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(["solve", *argv]))
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.count("\n") == 1 and words in err and "Traceback" not in err


def test_geometries_come_from_the_case_registry(capsys, monkeypatch):
    """A registered case gets a subcommand from its facts; a case flags cannot express gets none."""
    import dataclasses
    from typing import ClassVar

    from ngflow.cases import GEOMETRIES
    from ngflow.commands.solve import offered

    @dataclasses.dataclass(frozen=True)
    class Deep(ngflow.PlanarShear):
        name: ClassVar[str] = "deep"
        summary: ClassVar[str] = "a test geometry, planar underneath"
        parameter_help: ClassVar[dict] = {"height": "depth H/d (> 0)"}

    monkeypatch.setitem(GEOMETRIES, "deep", Deep)
    with pytest.raises(SystemExit):
        main(["solve", "--help"])
    listing = capsys.readouterr().out
    flat = " ".join(listing.split())
    for name, cls in GEOMETRIES.items():
        assert (f"\n    {name} " in listing) == offered(cls), name
        if offered(cls):
            assert " ".join(cls.summary.split()) in flat
    assert not offered(ngflow.StressField) and "stress-field" not in listing
    assert all(offered(c) for c in (ngflow.AnnularShear, ngflow.PlanarShear, ngflow.VerticalChute))
    code, out, _ = run(capsys, "solve", "deep", "--height", "20", "--wall-stress", "0.5", "--points", "200",
                       "--json")
    doc = json.loads(out)
    assert code == 0 and doc["geometry"] == "deep" and doc["parameters"]["height"] == 20
    assert doc["parameters"]["weight"] == 0.0 and doc["parameters"]["wall_stress"] == 0.5
    with pytest.raises(SystemExit):
        main(["solve", "deep", "--help"])
    help_text = capsys.readouterr().out
    assert "--height HEIGHT" in help_text and "depth H/d (> 0)" in help_text and "--weight" not in help_text
    assert "(--wall-speed SPEED | --wall-stress STRESS)" in help_text and "--write-failed" in help_text


def test_flags_defaults_follow_the_cases_and_ngflow_defaults(capsys):
    from ngflow import defaults

    with pytest.raises(SystemExit):
        main(["solve", "planar", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"default {defaults.POINTS}" in text and f"(default {defaults.MATERIAL})" in text
    code, out, _ = run(capsys, "solve", "planar", "--height", "40", "--wall-speed", "2.5", "--points", "200",
                       "--json")
    doc = json.loads(out)
    assert doc["parameters"]["weight"] == 0.0 and doc["material"]["name"] == defaults.MATERIAL
    assert len(doc["profile"]["x"]) == 200


LIGHT = """
import sys, time
start = time.perf_counter()
from ngflow.cli import main
for argv in (["--help"], ["paper", "--help"], ["fit", "--help"], ["solve", "--help"]):
    try:
        main(argv)
    except SystemExit:
        pass
    if argv != ["solve", "--help"]:
        heavy = sorted(m for m in ("numpy", "scipy", "matplotlib", "tqdm", "ngflow.cases", "ngflow.solvers")
                       if m in sys.modules)
        print(argv[0], heavy, file=sys.stderr)
"""


def test_help_imports_nothing_heavy():
    """What keeps --help fast is that it imports no numerics; its time is measured by benchmarks/startup.py."""
    proc = subprocess.run([sys.executable, "-c", LIGHT], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.splitlines() == ["--help []", "paper []", "fit []"]
    done = subprocess.run([sys.executable, "-m", "ngflow", "--help"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and "solve" in done.stdout and "paper" in done.stdout


def test_library_input_errors_from_the_console_are_one_line():
    proc = subprocess.run([sys.executable, "-m", "ngflow", "solve", "planar", "--height", "40", "--weight", "-1",
                           "--wall-speed", "1"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("ngflow: error: weight must be")


def test_a_case_with_its_own_default_material_keeps_it_on_the_command_line(capsys):
    """An inclined layer defaults to the dynamic form's glass beads; the CLI must not swap in the package
    default (a kk2012 layer has no stopping height)."""
    from ngflow.cases import InclinedLayer

    code, out, _ = run(capsys, "solve", "incline", "--thickness", "10", "--angle", "25", "--points", "200",
                       "--json")
    assert code == 0
    assert json.loads(out)["material"]["name"] == InclinedLayer.__dataclass_fields__["material"].default
