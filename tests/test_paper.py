"""``ngflow paper``: the panels of Kamrin & Koval (2012), figures 2-3, their files, checks and examples.

One run of the command (with the local law) feeds most tests; the numbers asserted are invariants of the
written data (stress fields, normalisations, the local law), independent solves, closed-form local-law
solutions, and the convergence of the flow as the wall speed falls.
"""

from __future__ import annotations

import io
import json
import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest

import ngflow
from ngflow import rheology as rh
from ngflow.cli import main
from ngflow.reproduction.paper import compute_paper, rate_independence
from ngflow.solvers import solve_local
from ngflow.io.atomic import write_files

MAT = ngflow.MATERIALS["kk2012-disks"]
ROOT = Path(__file__).resolve().parents[1]
PANELS = ("fig2a", "fig2b", "fig3a", "fig3b", "fig3c", "fig3d")
#: per panel: (number of cases with --with-local, {case kind: columns})
EXPECTED = {
    "fig2a": (5, ["r", "I", "mu", "shear_rate_ratio"]),
    "fig2b": (6, ["r", "I", "mu", "shear_rate_ratio"]),
    "fig3a": (8, ["r_minus_R", "v"]),
    "fig3b": (6, ["y", "v"]),
    "fig3c": (6, ["x", "v", "deficit"]),
    "fig3d": (4, ["mu", "xi2", "xi2_theory", "xi2_stderr", "informative"]),
}
UNITS = {"r": "d", "I": "-", "mu": "-", "shear_rate_ratio": "gdot/gdot_wall", "r_minus_R": "d", "y": "d",
         "x": "d", "xi2": "d^2", "xi2_theory": "d^2"}


def read_panel(path):
    """Parse a panel CSV: header dict (units, cases, case records) and {case: {column: array}}."""
    lines = Path(path).read_text().splitlines()
    header = [ln[2:] for ln in lines if ln.startswith("# ")]
    body = [ln for ln in lines if not ln.startswith("#")]
    names = body[0].split(",")
    rows = [ln.split(",") for ln in body[1:]]
    assert all(len(row) == len(names) for row in rows)
    units = dict(item.rsplit(" [", 1) for item in next(h for h in header if h.startswith("units: "))[7:].split("; "))
    units = {k: v.rstrip("]") for k, v in units.items()}
    n_cases = int(next(h for h in header if h.startswith("cases: "))[7:])
    records = {h.split(":", 1)[0][5:]: json.loads(h.split(": ", 1)[1]) for h in header if h.startswith("case ")}
    cases = {}
    for j, name in enumerate(names):
        key, col = name.split(":")
        field = [row[j] for row in rows]
        n = field.index("") if "" in field else len(field)     # shorter cases are padded with empty fields
        assert all(f == "" for f in field[n:])
        cases.setdefault(key, {})[col] = np.array([float(f) for f in field[:n]])
    return {"units": units, "n_cases": n_cases, "records": records}, cases


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper") / "figs"
    buf = io.StringIO()
    from contextlib import redirect_stdout

    from ngflow._threads import single_threaded_blas

    # the BLAS thread count is the caller's choice, not the library's: single-threaded, the fig. 3d
    # inversions take ~0.1 s instead of up to seconds on a loaded 2-core machine
    with redirect_stdout(buf), single_threaded_blas():
        code = main(["paper", "--out", str(out), "--with-local"])
    assert code == 0
    return out, buf.getvalue()


@pytest.fixture(scope="module")
def summary(paper_run):
    return json.loads((paper_run[0] / "summary.json").read_text())


def test_command_writes_every_file_and_reports_its_timing(paper_run):
    out, stdout = paper_run
    names = sorted(os.listdir(out))
    expected = sorted([f"{p}.csv" for p in PANELS] + [f"{p}.png" for p in PANELS]
                      + ["overview.png", "summary.json", "report.md"])
    assert names == expected            # and no temporary files left behind
    assert "computation" in stdout and "plotting" in stdout and "wrote 15 files" in stdout
    report = (out / "report.md").read_text()
    for p in PANELS:
        assert f"![{p}]({p}.png)" in report


@pytest.mark.parametrize("panel", PANELS)
def test_panel_csv_columns_units_and_case_count(paper_run, panel):
    meta, cases = read_panel(paper_run[0] / f"{panel}.csv")
    n_expected, model_columns = EXPECTED[panel]
    assert meta["n_cases"] == n_expected == len(cases) == len(meta["records"])
    for key, cols in cases.items():
        style = meta["records"][key]["style"]
        if style in ("model", "inferred") or (style == "local" and panel.startswith("fig3") and panel != "fig3d"):
            assert list(cols) == model_columns, key
        for col in cols:
            assert col in meta["units"], (key, col)
            if col in UNITS:
                assert meta["units"][col] == UNITS[col]
        lengths = {c.size for c in cols.values()}
        assert len(lengths) == 1 and lengths.pop() >= 100


def test_fig2_loci_follow_their_stress_field_and_the_local_law(paper_run, summary):
    """mu(r) = mu_wall (R/r)**2 in every annular case, gdot/gdot_wall = 1 at the wall, local law exact."""
    for panel, group in (("fig2a", "fig2a/fig3a annular"), ("fig2b", "fig2b annular")):
        meta, cases = read_panel(paper_run[0] / f"{panel}.csv")
        law = cases.pop("local_law")
        np.testing.assert_allclose(law["mu"], MAT.mu_s + MAT.b * law["I"], rtol=1e-10)
        assert len(cases) == len(summary["cases"][group])
        for (key, cols), rec in zip(cases.items(), summary["cases"][group]):
            radius = rec["parameters"]["radius"]
            np.testing.assert_allclose(cols["mu"], rec["scalars"]["mu_wall"] * (radius / cols["r"]) ** 2, rtol=1e-10)
            assert cols["r"][0] == radius and cols["shear_rate_ratio"][0] == 1.0
            assert np.all(cols["I"] >= 0.0)


def test_summary_scalars_match_independent_solves(summary):
    assert len(summary["cases"]["fig2a/fig3a annular"]) == 4 and len(summary["cases"]["fig2b annular"]) == 5
    assert len(summary["cases"]["fig3b planar"]) == 3 and len(summary["cases"]["fig3c chute"]) == 3
    assert len(summary["local_law"]) == 10
    res = ngflow.solve(ngflow.AnnularShear(radius=100, wall_speed=2.5))
    rec = next(r for r in summary["cases"]["fig2a/fig3a annular"] if r["parameters"]["radius"] == 100)
    assert rec["scalars"]["mu_wall"] == pytest.approx(res.scalars["mu_wall"], rel=1e-9)
    chute = ngflow.solve(ngflow.VerticalChute(width=40, weight=0.02))
    rec = next(r for r in summary["cases"]["fig3c chute"] if r["parameters"]["weight"] == 0.02)
    assert rec["scalars"]["center_velocity"] == pytest.approx(chute.scalars["center_velocity"], rel=1e-9)
    assert all(r["success"] for group in summary["cases"].values() for r in group)


def test_velocity_panels_are_normalised(paper_run):
    """v/V_wall = 1 at the moving wall (3a, 3b); in the chute v/v_cen + (v_cen - v)/v_cen = 1, two columns
    computed independently (from the wall, and from the centre line)."""
    for panel, coord in (("fig3a", "r_minus_R"), ("fig3b", "y")):
        _, cases = read_panel(paper_run[0] / f"{panel}.csv")
        for key, cols in cases.items():
            assert cols[coord][0] == 0.0 and cols["v"][0] == pytest.approx(1.0, rel=1e-8), key
            assert np.all(np.diff(cols["v"]) <= 1e-12), key
    _, cases = read_panel(paper_run[0] / "fig3c.csv")
    for key, cols in cases.items():
        np.testing.assert_allclose(cols["v"] + cols["deficit"], 1.0, atol=1e-8)
        assert cols["v"][cols["x"].size // 2] == pytest.approx(1.0, rel=1e-12)


def test_local_law_plugs(paper_run, summary):
    """The local law has no flow beyond the yield radius r_y = R sqrt(S/mu_s) (3a) and a rigid central plug
    |x| < mu_s/w_g in the chute (3c), where the nonlocal model creeps."""
    _, cases = read_panel(paper_run[0] / "fig3a.csv")
    for rec in summary["local_law"][:4]:
        radius, s = rec["parameters"]["radius"], rec["scalars"]["wall_shear_stress"]
        cols = cases[f"local_R{radius:g}"]
        r = cols["r_minus_R"] + radius
        r_y = radius * math.sqrt(s / MAT.mu_s)
        assert np.all(cols["v"][r > r_y * (1 + 1e-9)] == 0.0) and np.all(cols["v"][r < r_y * (1 - 1e-3)] > 0.0)
        model = cases[f"R{radius:g}"]
        beyond = (model["r_minus_R"] + radius > r_y) & (model["r_minus_R"] + radius < r_y + 5.0)
        assert np.all(model["v"][beyond] > 1e-8)
    _, cases = read_panel(paper_run[0] / "fig3c.csv")
    for w in (0.0175, 0.02, 0.0225):
        local = cases[f"local_wg{w:g}"]
        plug = np.abs(local["x"]) < MAT.mu_s / w * (1 - 1e-9)
        assert np.all(local["deficit"][plug] == 0.0)
        model = cases[f"wg{w:g}"]
        assert np.all(model["deficit"][np.abs(model["x"]) > 0.5] > 0.0)


def test_fig3d_round_trip_lands_on_eq4(paper_run, summary):
    """xi**2 inferred from each model profile equals eq. (4) within 1e-3 wherever informative and
    |mu - mu_s| > 0.02, on both sides of yield; the written theory columns are eq. (4)."""
    _, cases = read_panel(paper_run[0] / "fig3d.csv")
    theory = cases.pop("theory")
    np.testing.assert_allclose(theory["xi2"], rh.cooperativity_length(theory["mu"], MAT) ** 2, rtol=1e-12)
    assert sorted(cases) == ["annular", "chute", "planar"]
    for key, cols in cases.items():
        # 15 written digits of mu: xi^2 ~ |mu - mu_s|**-1.2 amplifies their rounding right at mu_s
        np.testing.assert_allclose(cols["xi2_theory"], rh.cooperativity_length(cols["mu"], MAT) ** 2, rtol=1e-7)
        with np.errstate(invalid="ignore"):
            sel = (cols["informative"] == 1) & (np.abs(cols["mu"] - MAT.mu_s) > 0.02)
        assert np.max(np.abs(cols["xi2"][sel] / cols["xi2_theory"][sel] - 1.0)) < 1e-3, key
        assert np.min(cols["mu"][sel]) < MAT.mu_s - 0.04 and np.max(cols["mu"][sel]) > MAT.mu_s + 0.07, key
    for row in summary["checks"]["xi_round_trip"]:
        assert row["max_relative_error"] < 1e-3 and row["points"] > 500


def test_rate_independence_of_fig2b(paper_run):
    """As V falls 2.5 -> 0.00025 (R = 50 d), the mu range and the shape of gdot(r)/gdot_wall converge:
    from the written data, their changes between successive decades shrink (by >= 5x over the last two),
    and at the slowest decade mu_wall moves by < 2e-3 and ln(gdot/gdot_wall) by < 0.1 out to r = 1.8 R."""
    _, cases = read_panel(paper_run[0] / "fig2b.csv")
    cases.pop("local_law")
    runs = [cases[f"V{v:g}"] for v in (2.5, 0.25, 0.025, 0.0025, 0.00025)]
    r_common = np.linspace(50.0, 90.0, 401)

    def shape(cols):
        ok = cols["shear_rate_ratio"] > 0
        return np.interp(r_common, cols["r"][ok], np.log(cols["shear_rate_ratio"][ok]))

    d_top = [abs(b["mu"][0] - a["mu"][0]) for a, b in zip(runs[:-1], runs[1:])]
    d_bottom = [abs(b["mu"][-1] - a["mu"][-1]) for a, b in zip(runs[:-1], runs[1:])]
    d_shape = [np.max(np.abs(shape(b) - shape(a))) for a, b in zip(runs[:-1], runs[1:])]
    for d in (d_top, d_bottom, d_shape):
        assert all(later < earlier / 2.0 for earlier, later in zip(d[:-1], d[1:])), d
        assert d[-1] < d[-2] / 5.0 and d[-2] < d[-3] / 5.0, d
    assert d_top[-1] < 2e-3 and d_shape[-1] < 0.1
    assert runs[-1]["mu"][0] == pytest.approx(MAT.mu_s, abs=1e-3)           # mu(r) -> mu_s (R/r)**2
    assert runs[-1]["mu"][-1] == pytest.approx(MAT.mu_s / 4.0, abs=3e-4)


@pytest.mark.parametrize("name, size", [(f"{p}.png", (468, 624)) for p in PANELS] + [("overview.png", (1040, 1820))])
def test_pngs_exist_and_are_not_blank(paper_run, name, size):
    from matplotlib.image import imread

    img = imread(paper_run[0] / name)
    assert img.shape[:2] == size
    gray = img[..., :3].mean(axis=2)
    assert gray.std() > 0.05
    assert 0.01 < np.mean(gray < 0.9) < 0.6       # ink, but not a filled page


# -- the local law in closed form ---------------------------------------------------------------------------------

def _annular_local_speed(radius, s):
    """V = R int_R^{r_y} (mu - mu_s)/(b r) dr with mu = S (R/r)^2, r_y = R sqrt(S/mu_s)."""
    return radius * (s / 2 - MAT.mu_s / 2 - MAT.mu_s / 2 * math.log(s / MAT.mu_s)) / MAT.b


def test_solve_local_annular_closed_form():
    res = solve_local(ngflow.AnnularShear(radius=50, wall_stress=0.5))
    assert res.velocity[0] == pytest.approx(_annular_local_speed(50, 0.5), rel=1e-6)
    driven = solve_local(ngflow.AnnularShear(radius=50, wall_speed=2.5))
    assert driven.velocity[0] == pytest.approx(2.5, rel=1e-10)
    assert _annular_local_speed(50, driven.scalars["wall_shear_stress"]) == pytest.approx(2.5, rel=1e-6)


def test_solve_local_chute_closed_form():
    """v_cen = int_{x_y}^{W/2} (w x - mu_s)/b dx, x_y = mu_s/w."""
    w, half = 0.02, 20.0
    x_y = MAT.mu_s / w
    expected = (w / 2 * (half ** 2 - x_y ** 2) - MAT.mu_s * (half - x_y)) / MAT.b
    res = solve_local(ngflow.VerticalChute(width=40, weight=w))
    assert res.scalars["center_velocity"] == pytest.approx(expected, rel=1e-6)
    np.testing.assert_allclose(res.velocity, res.velocity[::-1], rtol=0, atol=1e-14)


# -- bad input and atomic writes ------------------------------------------------------------------------------

@pytest.mark.parametrize("points", [3, True, 10.5, "2000", 10 ** 7])
def test_compute_paper_rejects_bad_points(points):
    with pytest.raises(ngflow.InputError, match=r"points must be an integer in \[50, 200000\]"):
        compute_paper(points=points)


def test_rate_independence_rejects_bad_reach():
    res = [ngflow.solve(ngflow.AnnularShear(radius=50, wall_speed=v)) for v in (2.5, 0.25)]
    with pytest.raises(ngflow.InputError, match=r"reach must be in \(1, 2\]"):
        rate_independence(res, reach=3.0)
    with pytest.raises(ngflow.InputError, match="radius 25"):
        rate_independence(res, radius=25.0)


def test_solve_local_rejects_non_cases():
    with pytest.raises(ngflow.InputError, match="case must be a FlowCase"):
        solve_local("annular")


def test_write_outputs_is_all_or_nothing(tmp_path):
    with pytest.raises(ngflow.InputError, match="plain file names"):
        write_files(tmp_path, {"a.csv": "1\n", "b.png": b"\x89PNG", "sub/c.csv": "2\n"})
    assert os.listdir(tmp_path) == []
    written = write_files(tmp_path / "new", {"a.csv": "1\n", "b.png": b"\x89PNG"})
    assert sorted(os.listdir(tmp_path / "new")) == ["a.csv", "b.png"] and len(written) == 2
    assert (tmp_path / "new" / "b.png").read_bytes() == b"\x89PNG"


def test_cli_bad_input_exits_2_with_one_line(tmp_path, capsys):
    assert main(["paper", "--points", "3", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "points must be an integer in [50, 200000]" in err
    assert not (tmp_path / "x").exists()
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["paper", "--out", str(blocker)]) == 2
    assert "--out must be a folder" in capsys.readouterr().err


# -- examples --------------------------------------------------------------------------------------------------

def _run_example(name, monkeypatch, tmp_path, *argv):
    """Run ``examples/name`` as ``python examples/name argv`` would, in this process (no new interpreter, no
    second import of numba), in ``tmp_path``."""
    import runpy

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", [str(ROOT / "examples" / name), *argv])
    runpy.run_path(str(ROOT / "examples" / name), run_name="__main__")


def test_example_paper_figures_runs(tmp_path, monkeypatch, capsys):
    """The example writes the 14 files of ``ngflow paper --with-local`` without the overview, and prints
    checks that match its own summary.json (rate independence, the fig. 3d round trip within 1e-3)."""
    from ngflow._threads import single_threaded_blas

    out = tmp_path / "figs"
    with single_threaded_blas():
        _run_example("paper_figures.py", monkeypatch, tmp_path, str(out))
    stdout = capsys.readouterr().out
    assert "wrote 14 files" in stdout and "fig3d annular" in stdout
    assert len(os.listdir(out)) == 14
    summary = json.loads((out / "summary.json").read_text())
    for row in summary["checks"]["xi_round_trip"]:
        assert row["max_relative_error"] < 1e-3
        assert f"fig3d {row['case']}: xi^2 within {row['max_relative_error']:.1e} of eq. (4)" in stdout
    for row in summary["checks"]["rate_independence"]["steps"]:
        assert f"mu_wall changes by {row['mu_wall_change']:.2e}" in stdout


def test_example_rate_independence_runs(tmp_path, monkeypatch, capsys):
    """Seven decades of V: the printed changes of mu(R) and of the gdot shape shrink at least fivefold per
    decade (after the first), and
    mu(R), mu(2R) tend to mu_s and mu_s/4 (the stress field alone sets the slow flow)."""
    png = tmp_path / "ri.png"
    _run_example("annular_shear_rate_independence.py", monkeypatch, tmp_path, "--png", str(png))
    stdout = capsys.readouterr().out
    rows = [ln.split() for ln in stdout.splitlines()[2:] if ln.strip() and not ln.startswith("wrote")]
    assert len(rows) == 7
    for column in (3, 4):          # the change of mu(R) and of the shape of gdot/gdot_wall per decade
        changes = [float(r[column]) for r in rows[1:]]
        assert all(b < a / 5 for a, b in zip(changes[1:-1], changes[2:])), changes
    slowest = rows[-1]
    assert float(slowest[0]) == 2.5e-6
    assert float(slowest[1]) == pytest.approx(MAT.mu_s, abs=1e-5)
    assert float(slowest[2]) == pytest.approx(MAT.mu_s / 4, abs=1e-5)
    assert png.stat().st_size > 10_000
