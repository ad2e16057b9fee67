"""Tests of the 3D DEM cases (spheres, ``dimension = 3``): the case, its packing and LAMMPS input, the volume
weights and the 3D coarse-graining against exact answers, a tiny LAMMPS homogeneous shear (250 spheres, 25
time units) and chute (200 spheres, 20; skipped without ``lmp``) checked against the momentum balance across
and along the flow.
"""

import math
import os

import numpy as np
import pytest

from ngflow.dem.cases import FIXED_WALL, FLOW, MOVING_WALL, case_from_dict, case_to_toml, load_case
from ngflow.dem.packing import initial_packing
from ngflow.dem.coarse import Frame, coarse_grain, sphere_slab_weights
from ngflow.dem.lammps_input import data_file, input_script
from ngflow.errors import InputError


def _case(geometry="planar_shear", **cell):
    extra = {"gravity": 0.05} if geometry != "planar_shear" else {}
    if geometry == "chute":
        extra["wall_speed"] = 0.0
    return case_from_dict({"geometry": geometry, "dimension": 3, "seed": 5, "grains": {"count": 300},
                           "cell": {"length": 6.0, "width": 5.0, **extra, **cell}})


def test_case_round_trip_and_bad_dimension(tmp_path):
    """A 3D case writes and reads back equal, with the 3D units in its header; dimension 4 is refused naming
    the key (the 3D annulus exists: tests/test_dem_annular_3d.py)."""
    case = _case()
    text = case_to_toml(case)
    assert "sqrt(P/rho_s)" in text and "dimension = 3" in text
    (tmp_path / "c.toml").write_text(text)
    assert load_case(tmp_path / "c.toml") == case
    for spec in ({"geometry": "planar_shear", "dimension": 4}, {"geometry": "chute", "dimension": 1}):
        with pytest.raises(InputError, match="dimension") as info:
            case_from_dict(spec, source="c3.toml")
        assert "c3.toml" in str(info.value)


@pytest.mark.parametrize("geometry", ["planar_shear", "chute"])
def test_packing_3d(geometry):
    """Spheres in [0.8, 1.2] d; each wall a grid of round(L) x round(W) glued spheres on one plane across the
    gradient direction; no flowing sphere overlaps another or a wall sphere (periodic along the flow and z);
    every flowing sphere between the walls and inside the box in z."""
    case = _case(geometry)
    pk = initial_packing(case)
    assert pk.position.shape == (pk.diameter.size, 3) and pk.box.shape == (3, 2)
    flow = pk.kind == FLOW
    d = pk.diameter[flow]
    assert d.size == 300 and d.min() >= 0.8 and d.max() <= 1.2
    fa, ga = case.flow_axis, case.gradient_axis
    for kind in (FIXED_WALL, MOVING_WALL):
        w = pk.kind == kind
        assert w.sum() == 6 * 5 and np.ptp(pk.position[w, ga]) == 0.0
    x = pk.position
    delta = x[:, None, :] - x[None, :, :]
    for axis, period in ((fa, case.length), (2, case.width)):
        delta[..., axis] -= period * np.round(delta[..., axis] / period)
    dist = np.sqrt((delta ** 2).sum(-1))
    contact = 0.5 * (pk.diameter[:, None] + pk.diameter[None, :])
    pair = flow[:, None] | flow[None, :]
    np.fill_diagonal(pair, False)
    assert np.all(dist[pair] >= contact[pair] * (1 - 1e-9))
    assert np.all((x[flow, ga] > pk.wall_positions[0]) & (x[flow, ga] < pk.wall_positions[1]))
    assert np.all((x[:, 2] >= 0) & (x[:, 2] < case.width))


def test_input_script_3d():
    """dimension 3, spheres of density 1 (rho_s), nve/sphere without disc, no enforce2d, the wall force
    P L W, dumps with z, vz, fz and the zz virial; the data file has the z box and coordinates."""
    case = _case("planar_gravity")
    s = input_script(case, 0, 1000, restart_in=None, restart_out="a", series="s", dump="d", dump_every=100)
    assert "dimension 3" in s and "set type * density 1" in s and "fix integrate flow nve/sphere\n" in s
    assert "enforce2d" not in s and "variable push equal -30/count(wall)" in s
    assert "x y z vx vy vz omegaz fx fy fz c_st[1] c_st[2] c_st[3] c_st[4]" in s
    assert "f_press[1]/30" in s and "gravity 0.05 vector 0 -1 0" in s
    text = data_file(case)
    assert "0 5 zlo zhi" in text and f"{initial_packing(case).diameter.size} atoms" in text


def test_sphere_slab_weights():
    """Volume fractions: a row sums to 1 inside the slabs; each entry is the integral of pi (r^2 - z^2) over
    the slab (trapezoid rule on 20,001 points, 1e-6); a sphere across one edge splits as the cap formula."""
    c = np.array([0.3, 1.7, 2.0])
    r = np.array([0.5, 0.4, 0.6])
    edges = np.linspace(-1.0, 4.0, 11)
    w = sphere_slab_weights(c, r, edges)
    assert w.sum(1) == pytest.approx(1.0, abs=1e-12)
    for i in range(c.size):
        for b in range(edges.size - 1):
            z = np.linspace(max(edges[b], c[i] - r[i]), min(edges[b + 1], c[i] + r[i]), 20001)
            exact = np.trapezoid(math.pi * np.maximum(r[i] ** 2 - (z - c[i]) ** 2, 0.0), z) if z[-1] > z[0] else 0.0
            assert w[i, b] == pytest.approx(exact / (4 / 3 * math.pi * r[i] ** 3), abs=1e-6)
    h = 0.2  # a cap of height r - h above the edge at c + h
    cap = math.pi * (0.5 - h) ** 2 * (3 * 0.5 - (0.5 - h)) / 3
    assert sphere_slab_weights([0.0], [0.5], [-1.0, h, 1.0])[0, 1] == pytest.approx(cap / (4 / 3 * math.pi / 8))


def _frames_3d(n_frames=8, n=6000, gap=10.0, L=6.0, W=5.0, gamma=0.1, seed=0):
    """Spheres d = 0.4 uniform in the slab (x flow, y gradient, z vorticity), v_x = gamma y, per-atom virial
    giving Pi_xx = 1.2, Pi_yy = 1.0, Pi_zz = 0.8, Pi_xy = -0.3 (S = -Pi * volume share)."""
    rng = np.random.default_rng(seed)
    frames = []
    share = L * W * (gap - 0.4) / n
    for k in range(n_frames):
        y = rng.uniform(0.2, gap - 0.2, n)
        cols = {"type": np.full(n, 1.0), "diameter": np.full(n, 0.4), "mass": np.full(n, math.pi / 6 * 0.064),
                "x": rng.uniform(0, L, n), "y": y, "z": rng.uniform(0, W, n),
                "vx": gamma * y + rng.normal(0, 0.01, n), "vy": rng.normal(0, 0.01, n), "vz": rng.normal(0, 0.01, n),
                "sxx": np.full(n, -1.2 * share), "syy": np.full(n, -1.0 * share), "szz": np.full(n, -0.8 * share),
                "sxy": np.full(n, 0.3 * share)}
        frames.append(Frame(step=k, box=np.array([[0, L], [0.0, gap], [0, W]]), columns=cols))
    return frames


def test_coarse_grain_3d_known_answers():
    """P = (Pi_xx + Pi_yy + Pi_zz) / 3 = 1, the vorticity normal stress 0.8, shear stress 0.3, mu = tau / P with
    tau the in-plane deviator, the packing fraction of the spheres' volume, v = gamma y and its slope, within the
    sampling noise (2 %); the 2D path on the same frames gives P = (Pi_xx + Pi_yy) / 2 instead."""
    pr = coarse_grain(_frames_3d(), 0, bin_width=1.0, blocks=4, dimension=3)
    f = pr.fields
    inner = slice(1, -1)
    assert f["pressure"][inner] == pytest.approx(1.0, rel=0.02)
    assert f["normal_stress_vorticity"][inner] == pytest.approx(0.8, rel=0.02)
    assert f["shear_stress"][inner] == pytest.approx(0.3, rel=0.02)
    tau = math.hypot(0.1, 0.3)
    assert f["mu"][inner] == pytest.approx(tau, rel=0.03)
    phi = 6000 * math.pi / 6 * 0.064 / (6 * 5 * 9.6)
    assert f["packing_fraction"][inner] == pytest.approx(phi, rel=0.02)
    assert f["velocity"][inner] == pytest.approx(0.1 * pr.position[inner], rel=0.02, abs=2e-3)
    assert f["shear_rate"][2:-2] == pytest.approx(0.1, rel=0.02)
    assert pr.scalars["width"] == 5.0 and pr.scalars["dimension"] == 3
    with pytest.raises(InputError, match="dimension"):
        coarse_grain(_frames_3d(n_frames=2, n=100), 0, blocks=2, dimension=4)


# ---------------------------------------------------------------------------------------------------------
# a tiny LAMMPS shear of spheres
# ---------------------------------------------------------------------------------------------------------
from test_dem import _lmp  # noqa: E402  (the lmp program, or a skip with the reason)


def test_homogeneous_shear_of_spheres(tmp_path):
    """250 spheres, L = W = 5, V = 1, 15 time units settling and 10 averaging: every flowing sphere's mass is
    pi/6 d^3 (rho_s = 1) to 1e-8 (the dump's 10 digits); away from the walls the normal stress across the flow
    equals the wall's
    normal stress (the time series) and the shear stress the wall's, each within 4 block errors + 5 %
    (momentum balance); no mean flow across; 99 % of the mass in the bins; the datasets read back."""
    exe = _lmp()
    from ngflow.commands.dem import run_and_write
    from ngflow.dem.coarse import read_dump
    from ngflow.io.spec import read_dataset
    from ngflow.io.tables import read_table

    case = case_from_dict({"geometry": "planar_shear", "dimension": 3, "grains": {"count": 250},
                           "contact": {"restitution": 0.5}, "cell": {"length": 5.0, "width": 5.0, "wall_speed": 1.0},
                           "run": {"chunk_time": 15.0, "max_time": 15.0, "sample_interval": 0.2},
                           "steady": {"window": 2.0}, "average": {"time": 10.0, "dump_interval": 0.2, "blocks": 5}})
    summary = run_and_write(case, str(tmp_path / "run"), str(tmp_path / "out"), lmp=exe)
    dump = sorted(p for p in os.listdir(tmp_path / "run") if p.startswith("dump-"))[0]
    fr = read_dump(tmp_path / "run" / dump)[0].columns
    flow = fr["type"] == FLOW
    assert fr["mass"][flow] == pytest.approx(math.pi / 6 * fr["diameter"][flow] ** 3, rel=1e-8)
    t = read_table(str(tmp_path / "out" / "profiles.csv"))
    series = read_table(str(tmp_path / "out" / "series.csv"))
    window = series["time"] > summary["average"][0]
    gap = summary["scalars"]["gap"]
    inner = (t["g"] > 1.5) & (t["g"] < gap - 1.5)
    sn = series["wall_normal_stress"][window].mean()
    tau = series["wall_shear_stress"][window].mean()
    assert np.all(np.abs(t["normal_stress_gradient"][inner] - sn)
                  < 4 * t["normal_stress_gradient_error"][inner] + 0.05 * sn)
    assert np.all(np.abs(t["shear_stress"][inner] - tau) < 4 * t["shear_stress_error"][inner] + 0.05 * tau)
    assert np.abs(t["gradient_velocity"][inner]).max() < 0.02
    assert "normal_stress_vorticity" in t
    sc = summary["scalars"]
    assert sc["mass_binned"] == pytest.approx(sc["mass_total"], rel=0.01)
    prof = read_dataset(str(tmp_path / "out" / "profile.toml"))
    assert prof.geometry == "planar" and prof.provenance["inputs"]["dimension"] == 3
    assert read_dataset(str(tmp_path / "out" / "mu_I.toml")).kind == "mu_I"


def test_chute_of_spheres_balances_momentum(tmp_path):
    """200 spheres, L = W = 4, gravity 0.1, 12 + 8 time units: the flow is down (v < 0 along y); the normal
    stress across the chute equals the pushed wall's within 4 block errors + 5 % in every bin; along the flow
    the shear stress grows across the chute as rho (g - a) (a from the centre-velocity series, the run still
    accelerating) within 15 %."""
    exe = _lmp()
    from ngflow.dem.pipeline import coarse_grain_case
    from ngflow.dem.run import read_series, run_case

    case = case_from_dict({"geometry": "chute", "dimension": 3, "grains": {"count": 200},
                           "contact": {"restitution": 0.5}, "cell": {"length": 4.0, "width": 4.0, "gravity": 0.1},
                           "run": {"chunk_time": 12.0, "max_time": 12.0, "sample_interval": 0.2},
                           "steady": {"window": 2.0}, "average": {"time": 8.0, "dump_interval": 0.2, "blocks": 5}})
    rec = run_case(case, tmp_path / "run", lmp=exe)
    pr = coarse_grain_case(case, [str(tmp_path / "run" / d) for d in rec.dumps])
    s = read_series(tmp_path / "run")
    w = s["time"] > rec.average_start
    sn = s["wall_normal_stress"][w].mean()
    assert np.all(pr.fields["velocity"] < 0)
    normal, err = pr.fields["normal_stress_gradient"], pr.errors["normal_stress_gradient"]
    assert np.all(np.abs(normal - sn) < 4 * err + 0.05 * sn)
    accel = -np.polyfit(s["time"][w], s["centre_velocity"][w], 1)[0]
    slope = np.polyfit(pr.position, pr.fields["shear_stress"], 1)[0]
    assert slope == pytest.approx(np.nanmean(pr.fields["density"]) * (case.gravity - accel), rel=0.15)


def test_3d_example_cases_load():
    """examples/dem/3d: a shear and a chute of spheres, valid 3D cases."""
    folder = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "examples", "dem", "3d")
    cases = [load_case(os.path.join(folder, f)) for f in sorted(os.listdir(folder)) if f.endswith(".toml")]
    assert {(c.geometry, c.dimension) for c in cases} == {("planar_shear", 3), ("chute", 3)}
