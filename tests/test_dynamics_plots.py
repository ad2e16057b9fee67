"""Issue 10 figures and progress: thresholds against angle or size, a transient run in space and time."""

from __future__ import annotations

import io
import types

import numpy as np
import pytest

import ngflow
from ngflow.cli import main

pytest.importorskip("matplotlib")


def test_threshold_plot_draws_the_curve_and_its_closed_form(tmp_path, capsys):
    from ngflow.analysis.threshold import threshold_curve
    from ngflow.plotting.dynamics import plot_threshold_curve

    curve = threshold_curve("incline", [22.0, 25.0, 30.0])
    ax = plot_threshold_curve(curve)
    line, formula = ax.lines[:2]
    np.testing.assert_array_equal(line.get_xdata(), curve.values)
    np.testing.assert_array_equal(line.get_ydata(), curve.critical)
    np.testing.assert_allclose(formula.get_ydata(), [5.07, 2.60, 1.71], atol=6e-3)   # (pi/2) A d / sqrt(tan - mu_s)
    out = tmp_path / "hstop.png"
    assert main(["threshold", "incline", "--angles", "22", "25", "--plot", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_space_time_plot_holds_the_run_and_the_cli_saves_enough_times(tmp_path, capsys):
    from ngflow.plotting.dynamics import plot_space_time

    res = ngflow.solve(ngflow.PlanarShear(height=10, wall_speed=1.0), method="transient-1d", t_end=5.0,
                       points=60, save_every=0.5)
    fig = plot_space_time(res)
    mesh = fig.axes[0].collections[0]
    image = np.asarray(mesh.get_array()).reshape(res.x.size, res.time.size)
    floor = mesh.norm.vmin    # a log colour scale: values below 1e-12 of the largest are drawn at the floor
    assert floor <= 1e-3 * res.velocity.max()
    np.testing.assert_array_equal(image, np.maximum(res.velocity, floor).T)
    out = tmp_path / "st.png"
    assert main(["transient", "planar", "--height", "10", "--wall-speed", "1", "--t-end", "5", "--points", "60",
                 "--plot", str(out)]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG"
    assert "fields written to" in capsys.readouterr().out


def test_transient_progress_bar_follows_simulated_time(monkeypatch):
    """On a terminal the bar is fed by a Progress observer and ends at t_end; elsewhere there is none."""
    from ngflow.commands import transient as cmd
    from ngflow.solvers.transient import solve_transient

    args = types.SimpleNamespace(no_progress=False, t_end=4.0)
    assert cmd._progress(args) == ((), None)            # pytest's stderr is not a terminal
    fake = io.StringIO()
    fake.isatty = lambda: True
    monkeypatch.setattr("sys.stderr", fake)
    observers, bar = cmd._progress(args)
    solve_transient(ngflow.PlanarShear(height=10, wall_speed=1.0), 4.0, points=60, observers=observers)
    bar.close()
    assert bar.n == pytest.approx(4.0, rel=0.02) and "ngflow transient" in fake.getvalue()


def test_flow_rule_rests_below_h_stop_and_tends_to_the_bagnold_froude_number():
    """Fr = u_mean/sqrt(g H) is 0 below H_stop, grows from 0 just above it, and tends to the linear local
    law's thick-layer value (2/5) I sqrt(phi cos theta) H (deficit ~ 1/H); the ratio to it depends on H/H_stop
    alone, the same at every angle."""
    from ngflow.analysis.threshold import flow_rule
    from ngflow.plotting.dynamics import plot_flow_rule

    ratios = [0.95, 1.05, 10.0, 40.0]
    rules = {a: flow_rule(a, ratios) for a in (22.0, 30.0)}
    for rule in rules.values():
        fr, bag = rule["froude"], rule["bagnold_froude"]
        assert fr[0] == 0.0 and rule["status"][0] == 20
        assert 0.0 < fr[1] < 0.05 * bag[1]
        assert 0.93 < fr[3] / bag[3] < 1.0 and (1 - fr[3] / bag[3]) < 0.5 * (1 - fr[2] / bag[2])
    np.testing.assert_allclose(rules[22.0]["froude"][1:] / rules[22.0]["bagnold_froude"][1:],
                               rules[30.0]["froude"][1:] / rules[30.0]["bagnold_froude"][1:], rtol=1e-4)
    ax = plot_flow_rule(rules)
    np.testing.assert_array_equal(ax.lines[1].get_ydata(), rules[30.0]["froude"])
