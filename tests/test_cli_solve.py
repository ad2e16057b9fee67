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
