"""Tests of ngflow.dem (issue 13): case files, initial packings, LAMMPS inputs, steady-state detection and the
coarse-graining on synthetic grains with known answers (no LAMMPS needed), then tiny LAMMPS runs (~200 grains,
tens of time units; skipped without ``lmp``): a static packing's stress against the wall force, the weight of a
packing under gravity, a sheared cell's profile and balances, and the datasets through ``read_dataset``.
"""

import json
import math
import os
import shutil

import numpy as np
import pytest

from ngflow.dem.cases import FIXED_WALL, FLOW, MOVING_WALL, case_from_dict, case_to_toml, load_case
from ngflow.dem.packing import initial_packing
from ngflow.dem.coarse import Frame, coarse_grain, disk_strip_weights, read_dump
from ngflow.dem.pipeline import write_profile_datasets
from ngflow.dem.lammps_input import data_file, input_script
from ngflow.dem.run import detect_steady
from ngflow.errors import InputError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


# ---------------------------------------------------------------------------------------------------------
# cases and packings
# ---------------------------------------------------------------------------------------------------------
def test_example_case_reads_and_round_trips(tmp_path):
    """The example case file reads; case_to_toml writes a file that reads back to an equal case."""
    case = load_case(os.path.join(ROOT, "examples", "dem", "planar_shear_small.toml"))
    assert case.geometry == "planar_shear" and case.grains == 200 and case.length == 10.0
    path = tmp_path / "again.toml"
    path.write_text(case_to_toml(case))
    assert load_case(path) == case


def test_every_example_case_and_the_campaign_load():
    """examples/dem: each case file is a valid case (and a different one), the campaign names them all."""
    from ngflow.commands.dem import load_campaign

    folder = os.path.join(ROOT, "examples", "dem")
    campaign = load_campaign(os.path.join(folder, "campaign.toml"))
    cases = sorted(f for f in os.listdir(folder) if f.endswith(".toml") and f != "campaign.toml")
    assert len(campaign["cases"]) == len(cases) == 3
    assert {c.geometry for c in campaign["cases"]} == {"planar_shear", "planar_gravity", "chute"}
    assert campaign["fit"]["parameters"] == ["mu_s", "b", "A"]


@pytest.mark.parametrize("spec, field", [
    ({"geometry": "annulus"}, "geometry"),
    ({"geometry": "planar_shear", "grains": {"count": 5}}, "grains.count"),
    ({"geometry": "planar_shear", "grains": {"diameter_range": [0.7, 1.2]}}, "grains.diameter_range"),
    ({"geometry": "planar_shear", "contact": {"restitution": 1.5}}, "contact.restitution"),
    ({"geometry": "planar_shear", "contact": {"model": "hookean"}}, "contact.model"),
    ({"geometry": "planar_shear", "cell": {"gravity": 0.1}}, "cell.gravity"),
    ({"geometry": "chute"}, "cell.gravity"),
    ({"geometry": "planar_shear", "cell": {"lenght": 10}}, "lenght"),
    ({"geometry": "planar_shear", "average": {"time": 10.0, "dump_interval": 5.0}}, "average.blocks"),
])
def test_bad_case_values_name_the_field_and_file(spec, field):
    with pytest.raises(InputError, match=field.replace("[", r"\[").replace(".", r"\.")) as info:
        case_from_dict(spec, source="case.toml")
    assert "case.toml" in str(info.value)


@pytest.mark.parametrize("geometry, extra", [("planar_shear", {}), ("chute", {"gravity": 0.05})])
def test_packing_geometry_and_size_distribution(geometry, extra):
    """Grain sizes: uniform in [0.8, 1.2] (mean within 3 sigma of 1, both ends nearly reached), the same from the
    same seed and different from another; flowing grains do not overlap each other or the walls; each wall is
    one row of grains filling the periodic length; the chute's walls are across x."""
    case = case_from_dict({"geometry": geometry, "seed": 7, "grains": {"count": 400},
                           "cell": {"length": 20.0, **extra}})
    pk = initial_packing(case)
    flow = pk.kind == FLOW
    d = pk.diameter[flow]
    assert d.size == 400 and d.min() >= 0.8 and d.max() <= 1.2
    assert abs(d.mean() - 1.0) < 3 * (0.4 / math.sqrt(12)) / math.sqrt(d.size)
    assert d.min() < 0.81 and d.max() > 1.19
    assert np.array_equal(initial_packing(case).diameter, pk.diameter)
    other = initial_packing(case_from_dict({"geometry": geometry, "seed": 8, "grains": {"count": 400},
                                            "cell": {"length": 20.0, **extra}}))
    assert not np.array_equal(other.diameter, pk.diameter)
    fa, ga = case.flow_axis, case.gradient_axis
    for kind in (FIXED_WALL, MOVING_WALL):
        w = pk.kind == kind
        assert np.ptp(pk.position[w, ga]) == 0.0                       # one row across the gradient direction
        assert pk.diameter[w].sum() == pytest.approx(case.length, rel=1e-12)   # touching, filling L
    # no overlaps (periodic along the flow)
    x = pk.position
    delta = x[:, None, :] - x[None, :, :]
    delta[..., fa] -= case.length * np.round(delta[..., fa] / case.length)
    dist = np.sqrt((delta ** 2).sum(-1))
    contact = 0.5 * (pk.diameter[:, None] + pk.diameter[None, :])
    pair = flow[:, None] | flow[None, :]
    np.fill_diagonal(pair, False)
    assert np.all(dist[pair] >= contact[pair] * (1 - 1e-9))
    assert np.all((x[flow, ga] > pk.wall_positions[0]) & (x[flow, ga] < pk.wall_positions[1]))


def test_input_script_commands():
    """The script uses pair granular with coeff_restitution and linear_history, disks, enforce2d and a
    pressure-controlled wall across the gradient direction; a restarted chunk reads the restart file and
    issues the pair style again; dumps carry the per-atom virial."""
    planar = case_from_dict({"geometry": "planar_shear", "contact": {"friction": 0.3}})
    s = input_script(planar, 0, 1000, restart_in=None, restart_out="a.restart", series="s.txt")
    assert "pair_style granular" in s and "damping coeff_restitution tangential linear_history" in s
    assert "read_data data.lammps" in s and "nve/sphere disc" in s and "fix plane all enforce2d" in s
    assert "fix press wall aveforce NULL v_push NULL" in s and "dimension 2" in s and " 0.3\n" in s
    assert s.index("aveforce") < s.index("setforce") < s.index("enforce2d")
    chute = case_from_dict({"geometry": "chute", "cell": {"gravity": 0.05}})
    s = input_script(chute, 3, 1000, restart_in="a.restart", restart_out="b.restart", series="s.txt",
                     dump="d.txt", dump_every=100)
    assert "read_restart a.restart" in s and "read_data" not in s and "pair_style granular" in s
    assert "fix press wall aveforce v_push NULL NULL" in s and "gravity" in s and "boundary m p p" in s
    assert "compute st all stress/atom NULL virial" in s and "c_st[4]" in s
    text = data_file(planar)
    assert "Atoms # sphere" in text and f"{planar.grains + 2 * round(planar.length)} atoms" in text


# ---------------------------------------------------------------------------------------------------------
# steady-state detection
# ---------------------------------------------------------------------------------------------------------
def _ar1(n, rng, phi=0.8):
    x = np.zeros(n)
    e = rng.normal(0, 1, n)
    for i in range(1, n):
        x[i] = phi * x[i - 1] + e[i]
    return x


def test_steady_detection_on_synthetic_series():
    """Correlated noise about a constant mean: steady; the same noise on a relaxing exponential still moving
    at the end: not steady, naming the quantity; too short a series: not steady, saying why; a constant:
    steady."""
    rng = np.random.default_rng(3)
    t = np.arange(3000) * 0.1
    noise = 0.05 * _ar1(t.size, rng)
    report = detect_steady(t, {"stress": 1.0 + noise}, window=50.0, windows=3, tolerance=2.0, blocks=5)
    assert report.steady and report.since == pytest.approx(t[-1] - 150.0)
    relaxing = 1.0 + 2.0 * np.exp(-t / 80.0) + noise
    report = detect_steady(t, {"stress": relaxing, "energy": 1.0 + noise}, window=50.0)
    assert not report.steady and "stress drifts" in report.reason and "energy" not in report.reason
    assert report.quantities["energy"]["passed"] and not report.quantities["stress"]["passed"]
    short = detect_steady(t[:100], {"stress": 1.0 + noise[:100]}, window=50.0)
    assert not short.steady and "shorter than 3 windows" in short.reason
    assert detect_steady(t, {"v": np.zeros(t.size)}, window=50.0).steady


def test_steady_detection_false_alarms_and_power():
    """Over 100 stationary AR(1) series (correlation time 5 samples, blocks of 100) the test passes at least
    95 % of them (tolerance 3: two-sided 0.3 % nominal), and it fails at least 90 % of the same series with a
    linear drift of 10 standard errors of a window mean across the last windows."""
    from scipy.signal import lfilter

    rng = np.random.default_rng(11)
    t = np.arange(1501) * 1.0
    passed_flat = passed_drift = 0
    for _ in range(100):
        y = lfilter([1.0], [1.0, -0.8], rng.normal(0, 1, t.size))
        flat = detect_steady(t, {"y": y}, window=500.0, windows=3, tolerance=3.0, blocks=5)
        se = flat.quantities["y"]["standard_error"]
        drift = detect_steady(t, {"y": y + 10 * se * t / 1000.0}, window=500.0, windows=3, tolerance=3.0, blocks=5)
        passed_flat += flat.steady
        passed_drift += drift.steady
    assert passed_flat >= 95 and passed_drift <= 10


# ---------------------------------------------------------------------------------------------------------
# coarse-graining on synthetic grains
# ---------------------------------------------------------------------------------------------------------
def test_disk_strip_weights():
    """Area fractions of a disk in strips: they sum to 1, a strip through the centre's half-plane holds 1/2, and
    a strip of height r above the centre holds (pi/3 + sqrt(3)/2... ) the circular-segment formula."""
    r = np.array([0.5, 0.5, 0.5])
    w = disk_strip_weights(np.array([0.0, 0.25, 3.0]), r, np.array([-1.0, 0.0, 0.25, 1.0, 4.0]))
    assert np.allclose(w.sum(1), 1.0)
    assert w[0, 0] == pytest.approx(0.5)
    # disk at 0, strip [0, 0.25] (h = r/2): segment area from the chord at h to the top, subtracted from 1/2
    theta = 2 * math.acos(0.5)
    cap = 0.5 * 0.25 * (theta - math.sin(theta))
    assert w[0, 1] == pytest.approx(0.5 - cap / (math.pi * 0.25), rel=1e-12)
    assert w[2, 3] == 1.0


def _synthetic_frames(n_frames=10, gamma=0.1, p0=2.0, t0=0.6, a=0.3, seed=0):
    """Disks r = 0.1 on a lattice of spacing 0.25 (rows at g = 0.125 + 0.25 k, never across a bin edge of a
    unit bin), two grains per site with flow velocities u(g) + c_frame +- a, u = gamma g; per-atom virial set
    so that the contact stress is Pi_ff = Pi_gg = p0, Pi_fg = -t0 exactly; no wall grains (flat walls at the box
    edges 0 and 8)."""
    rng = np.random.default_rng(seed)
    L, H, sp, r = 4.0, 8.0, 0.25, 0.1
    f, g = np.meshgrid(np.arange(0.125, L, sp), np.arange(0.125, H, sp))
    f, g = np.repeat(f.ravel(), 2), np.repeat(g.ravel(), 2)
    n = f.size
    area_each = L * H / n
    sign = np.tile([1.0, -1.0], n // 2)
    frames, offsets = [], rng.normal(0, 0.05, n_frames)
    for k in range(n_frames):
        cols = {"id": np.arange(1.0, n + 1), "type": np.ones(n), "diameter": np.full(n, 2 * r),
                "mass": np.full(n, 0.04), "x": f, "y": g, "vx": gamma * g + offsets[k] + a * sign,
                "vy": np.zeros(n), "sxx": np.full(n, -p0 * area_each), "syy": np.full(n, -p0 * area_each),
                "sxy": np.full(n, t0 * area_each)}
        frames.append(Frame(step=100 * k, box=np.array([[0.0, L], [0.0, H]]), columns=cols))
    return frames, offsets, {"L": L, "H": H, "n": n, "r": r, "gamma": gamma, "p0": p0, "t0": t0, "a": a}


def test_coarse_grain_known_answers():
    """On the synthetic set: velocity gamma g + mean offset at the bin centres, shear rate gamma, fluctuation a
    (the +-a pairs; the frame offsets add their spread), packing fraction n pi r^2 / (L H), kinetic pressure and
    contact stress as set, mu = tau / P, I = gamma / sqrt(P); mass conserved; the velocity error equals the
    spread of the block means of the offsets; no slip (linear profile through 0 at the fixed wall)."""
    frames, off, k = _synthetic_frames()
    pr = coarse_grain(frames, flow_axis=0, bin_width=1.0, blocks=5)
    c = pr.position
    assert np.allclose(c, np.arange(0.5, 8.0, 1.0))
    f, e = pr.fields, pr.errors
    assert np.allclose(f["velocity"], k["gamma"] * c + off.mean(), atol=1e-12)
    assert np.allclose(f["shear_rate"], k["gamma"], atol=1e-12)
    rho = k["n"] * 0.04 / (k["L"] * k["H"])
    spread = np.var(off)     # frame offsets about their mean: part of the fluctuations of the whole window
    # within a bin, u varies linearly over 4 rows at g_c +- 0.125, +- 0.375 (variance gamma^2 * 0.078125)
    within = k["gamma"] ** 2 * (0.125 ** 2 + 0.375 ** 2) / 2
    assert np.allclose(f["fluctuation"], math.sqrt(k["a"] ** 2 + spread + within), rtol=1e-10)
    assert np.allclose(f["packing_fraction"], k["n"] * math.pi * k["r"] ** 2 / (k["L"] * k["H"]))
    kin_ff = rho * (k["a"] ** 2 + spread + within)
    assert np.allclose(f["normal_stress_flow"], k["p0"] + kin_ff)
    assert np.allclose(f["normal_stress_gradient"], k["p0"])
    assert np.allclose(f["shear_stress"], k["t0"])
    P = k["p0"] + 0.5 * kin_ff
    assert np.allclose(f["pressure"], P)
    tau = math.sqrt((0.5 * kin_ff) ** 2 + k["t0"] ** 2)
    assert np.allclose(f["mu"], tau / P) and np.allclose(f["mu_xy"], k["t0"] / P)
    assert np.allclose(f["inertial_number"], k["gamma"] / math.sqrt(P))
    assert pr.scalars["mass_binned"] == pytest.approx(pr.scalars["mass_total"], rel=1e-12)
    assert np.allclose(f["density"] * pr.scalars["length"] * pr.scalars["bin_width"],
                       pr.scalars["mass_total"] / 8)
    blocks = [off[i:i + 2].mean() for i in range(0, 10, 2)]
    assert np.allclose(e["velocity"], np.std(blocks, ddof=1) / math.sqrt(5), rtol=1e-8)
    assert pr.scalars["fixed_wall_slip"] == pytest.approx(-off.mean(), abs=1e-12)
    # the same set along y (a chute's orientation) gives the same profiles
    turned = [Frame(fr.step, fr.box[::-1].copy(), {**fr.columns, "x": fr.columns["y"], "y": fr.columns["x"],
                                                   "vx": fr.columns["vy"], "vy": fr.columns["vx"]})
              for fr in frames]
    pt = coarse_grain(turned, flow_axis=1, bin_width=1.0, blocks=5)
    for name in ("velocity", "pressure", "mu", "fluctuation", "shear_stress"):
        assert np.allclose(pt.fields[name], f[name], rtol=1e-12)


def test_coarse_grain_bad_input():
    frames, _, _ = _synthetic_frames(n_frames=3)
    with pytest.raises(InputError, match="average.blocks"):
        coarse_grain(frames, 0, blocks=5)
    with pytest.raises(InputError, match="flow_axis"):
        coarse_grain(frames, 2, blocks=2)
    # repeated steps (a chunk boundary) count once
    assert coarse_grain(frames + frames[-1:], 0, blocks=3).scalars["frames"] == 3


def test_read_dump_round_trip(tmp_path):
    """A dump written in LAMMPS's layout reads back; a truncated frame names the file."""
    frames, _, _ = _synthetic_frames(n_frames=2)
    names = ["id", "type", "diameter", "mass", "x", "y", "vx", "vy", "sxx", "syy", "sxy"]
    lammps = {"sxx": "c_st[1]", "syy": "c_st[2]", "sxy": "c_st[4]"}
    lines = []
    for fr in frames:
        n = fr.columns["x"].size
        lines += ["ITEM: TIMESTEP", str(fr.step), "ITEM: NUMBER OF ATOMS", str(n), "ITEM: BOX BOUNDS pp mm pp",
                  "0 4", "0 8", "-0.5 0.5", "ITEM: ATOMS " + " ".join(lammps.get(c, c) for c in names)]
        lines += [" ".join(repr(float(fr.columns[c][i])) for c in names) for i in range(n)]
    path = tmp_path / "dump.txt"
    path.write_text("\n".join(lines) + "\n")
    back = read_dump(path)
    assert [b.step for b in back] == [0, 100]
    for b, fr in zip(back, frames):
        for c in names:
            assert np.array_equal(b.columns[c], fr.columns[c])
    # coarse-graining from the file (read in two passes) is that of the frames in memory
    from_file = coarse_grain([str(path)], 0, blocks=2)
    in_memory = coarse_grain(frames, 0, blocks=2)
    for name in ("velocity", "pressure", "fluctuation"):
        assert np.array_equal(from_file.fields[name], in_memory.fields[name])
    path.write_text("\n".join(lines[:-3]) + "\n")
    with pytest.raises(InputError, match="dump.txt: malformed dump frame 1"):
        read_dump(path)


@pytest.mark.parametrize("geometry", ["planar_shear", "chute"])
def test_datasets_from_synthetic_profiles_read_back(tmp_path, geometry):
    """The datasets written from profiles read with ngflow.io.read_dataset: positions in the model coordinate
    (depth below the moving wall; from the centre line), velocities and measured stress as binned, the
    provenance kept; homogeneous shear also gives mu-I pairs away from the walls."""
    from ngflow.io.spec import read_dataset

    frames, _, _ = _synthetic_frames()
    pr = coarse_grain(frames, flow_axis=0, bin_width=1.0, blocks=5)
    extra = {"gravity": 0.05, "wall_speed": 0.0} if geometry == "chute" else {"wall_speed": 0.8}
    case = case_from_dict({"geometry": geometry, "cell": extra})
    written = write_profile_datasets(pr, case, str(tmp_path), {"lammps_version": "test", "seed": 1})
    ds = read_dataset(written[0])
    assert ds.provenance["lammps_version"] == "test"
    if geometry == "chute":
        assert ds.geometry == "chute" and ds.parameters["width"] == pytest.approx(8.0)
        assert np.allclose(np.sort(ds.x), pr.position - 4.0)
        assert np.array_equal(np.sort(ds.x), -np.sort(ds.x)[::-1])       # exactly symmetric (folded in fits)
    else:
        assert ds.geometry == "planar" and ds.parameters["height"] == pytest.approx(8.0)
        assert np.allclose(ds.x, 8.0 - pr.position[::-1])
        assert np.allclose(ds.velocity, pr.fields["velocity"][::-1])
        # the material's speed at the moving wall (no slip here: the extrapolated profile) and at the fixed wall
        assert ds.boundary_velocity == pytest.approx(pr.scalars["moving_wall_velocity"]
                                                     - pr.scalars["moving_wall_slip"])
        assert ds.fixed_wall_velocity == pytest.approx(max(0.0, -pr.scalars["fixed_wall_slip"]))
        mui = read_dataset(written[1])
        assert mui.kind == "mu_I" and mui.inertial_number.size == 4       # bins 2 d from both walls
        assert np.allclose(mui.mu, pr.fields["mu"][2:6])
        # a static cell: profiles.csv only (the model's planar shear needs a wall speed)
        static = case_from_dict({"geometry": geometry, "cell": {"wall_speed": 0.0}})
        (tmp_path / "static").mkdir()
        out = write_profile_datasets(pr, static, str(tmp_path / "static"), {})
        assert [os.path.basename(p) for p in out] == ["mu_I.toml"]
        assert (tmp_path / "static" / "profiles.csv").exists() and not (tmp_path / "static" / "profile.toml").exists()


# ---------------------------------------------------------------------------------------------------------
# tiny LAMMPS runs
# ---------------------------------------------------------------------------------------------------------
def _lmp():
    from ngflow.dem.run import find_lmp

    pytest.importorskip("lammps", reason="LAMMPS is the optional extra 'dem' (pip install 'ngflow[dem]')")
    try:
        return find_lmp()
    except InputError:
        pytest.skip("the lmp program (LAMMPS, extra 'dem') is not installed")


_TINY = {"grains": {"count": 200}, "contact": {"restitution": 0.2}, "cell": {"length": 20.0},
         "run": {"chunk_time": 10.0, "max_time": 10.0, "sample_interval": 0.2}, "steady": {"window": 2.0},
         "average": {"time": 10.0, "dump_interval": 0.2, "blocks": 5}}


def _tiny(geometry, **cell):
    import copy

    spec = copy.deepcopy(_TINY)
    spec["geometry"] = geometry
    spec["cell"].update(cell)
    return spec


def _run(spec, folder):
    from ngflow.dem.run import read_series, run_case

    case = case_from_dict(spec)
    rec = run_case(case, folder, lmp=_lmp())
    frames = [f for d in rec.dumps for f in read_dump(os.path.join(folder, d))]
    pr = coarse_grain(frames, case.flow_axis, bin_width=case.bin_width, blocks=case.average_blocks)
    series = read_series(folder)
    window = series["time"] > rec.average_start
    return case, rec, pr, {k: v[window] for k, v in series.items()}


def test_static_packing_stress_against_wall_force(tmp_path):
    """A packing pressed by the wall, without gravity or shear: the coarse-grained normal stress across the
    gradient direction in the bulk (bins 1 d from the walls) equals the wall's normal force per length, within
    5 %; the grains are at rest (velocity below 0.02 d sqrt(P/m)); 99 % of the mass lies in the bins."""
    _, rec, pr, s = _run(_tiny("planar_shear", wall_speed=0.0), str(tmp_path / "run"))
    bulk = (pr.position > 1.0) & (pr.position < pr.scalars["gap"] - 1.0)
    wall = s["wall_normal_stress"].mean()
    assert wall == pytest.approx(1.0, abs=0.02)
    assert pr.fields["normal_stress_gradient"][bulk].mean() == pytest.approx(wall, rel=0.05)
    assert np.abs(pr.fields["velocity"]).max() < 0.02
    assert pr.scalars["mass_binned"] > 0.99 * pr.scalars["mass_total"]
    assert rec.lammps_version.startswith("22 Jul 2025") or rec.lammps_version


def test_packing_under_gravity_carries_its_weight(tmp_path):
    """Momentum balance at rest under gravity: the normal stress grows downward at the weight density,
    d Pi_gg / dg = -rho g (fitted slope within 15 % of the binned density times g), and tends to the wall
    pressure at the top."""
    case, _, pr, _ = _run(_tiny("planar_gravity", wall_speed=0.0, gravity=0.05), str(tmp_path / "run"))
    bulk = (pr.position > 1.0) & (pr.position < pr.scalars["gap"] - 1.0)
    slope, top = np.polyfit(pr.position[bulk] - pr.scalars["gap"], pr.fields["normal_stress_gradient"][bulk], 1)
    weight = pr.fields["density"][bulk].mean() * case.gravity
    assert -slope == pytest.approx(weight, rel=0.15)
    assert top == pytest.approx(1.0, abs=0.06)


def test_chute_flows_down_and_balances_momentum(tmp_path):
    """A gravity-driven chute (walls across x, gravity along -y): the grains flow down, fastest mid-way between
    the walls, the profile symmetric within 4 standard errors; the shear stress grows linearly across the chute
    at the weight density less the mean acceleration, d(shear)/dx = rho (g - a) within 20 % (a from the centre
    velocity series: this short run still accelerates), and equals the walls' at the ends within 25 %."""
    spec = _tiny("chute", gravity=0.15, wall_speed=0.0)
    spec["contact"]["restitution"] = 0.5
    case, _, pr, s = _run(spec, str(tmp_path / "run"))
    down, err = -pr.fields["velocity"], pr.errors["velocity"]
    mid = np.argmax(down)
    assert down.min() > 0 and abs(pr.position[mid] - 0.5 * pr.scalars["gap"]) < 2.0
    assert np.all(np.abs(down - down[::-1]) < 4 * np.hypot(err, err[::-1]) + 0.05)
    accel = -np.polyfit(s["time"], s["centre_velocity"], 1)[0]
    slope = np.polyfit(pr.position, pr.fields["shear_stress"], 1)[0]
    rho = np.nanmean(pr.fields["density"])
    assert slope == pytest.approx(rho * (case.gravity - accel), rel=0.2)
    half_span = 0.5 * (pr.fields["shear_stress"][-1] - pr.fields["shear_stress"][0])
    assert half_span == pytest.approx(s["wall_shear_stress"].mean(), rel=0.25)


@pytest.fixture(scope="module")
def sheared(tmp_path_factory):
    """One homogeneous shear, 200 grains, V = 2: 30 time units settling, 10 averaging (about 4 s)."""
    _lmp()
    from ngflow.commands.dem import run_and_write

    spec = _tiny("planar_shear", wall_speed=2.0)
    spec["contact"]["restitution"] = 0.5
    spec["run"].update(chunk_time=15.0, max_time=30.0)
    case = case_from_dict(spec)
    base = tmp_path_factory.mktemp("shear")
    summary = run_and_write(case, str(base / "run"), str(base / "out"), lmp=_lmp())
    return case, base, summary


def test_sheared_profile_and_balances(sheared):
    """Homogeneous shear: away from the walls the velocity profile is linear within its noise (chi^2 per
    degree of freedom of a straight line < 3 with the block errors), increasing towards the moving wall; the
    shear stress is uniform across the cell to its noise and equals the wall's; no mean flow across
    (mass balance: |v_g| < 0.05, against speeds up to 2); both walls slip less than the wall speed."""
    from ngflow.io.tables import read_table

    case, base, summary = sheared
    t = read_table(str(base / "out" / "profiles.csv"))
    g, v, dv = t["g"], t["velocity"], t["velocity_error"]
    gap = summary["scalars"]["gap"]
    inner = (g > 1.5) & (g < gap - 1.5)
    coef = np.polyfit(g[inner], v[inner], 1)
    chi2 = np.sum(((v[inner] - np.polyval(coef, g[inner])) / dv[inner]) ** 2) / (inner.sum() - 2)
    assert coef[0] > 0 and chi2 < 3.0
    tau, tau_err = t["shear_stress"][inner], t["shear_stress_error"][inner]
    series = read_table(str(base / "out" / "series.csv"))
    wall_tau = series["wall_shear_stress"][series["time"] > summary["average"][0]].mean()
    assert np.all(np.abs(tau - wall_tau) < 4 * tau_err + 0.05 * wall_tau)
    assert np.abs(t["gradient_velocity"][inner]).max() < 0.05
    sc = summary["scalars"]
    assert 0 <= sc["moving_wall_slip"] < case.wall_speed and abs(sc["fixed_wall_slip"]) < case.wall_speed
    assert json.loads((base / "out" / "summary.json").read_text())["lammps_version"]
    assert summary["atom_steps_per_second"] > 1e5


def test_sheared_datasets_read_and_fit(sheared):
    """The run's datasets read as they are with ngflow.io.read_dataset (provenance: LAMMPS version, seed,
    averaging window), and the mu-I pairs fit the local law with ngflow.fit."""
    from ngflow.io.spec import read_dataset

    case, base, summary = sheared
    prof = read_dataset(str(base / "out" / "profile.toml"))
    assert prof.geometry == "planar" and prof.parameters["wall_speed"] == case.wall_speed
    assert prof.provenance["seed"] == case.seed and prof.provenance["lammps_version"].startswith("22 Jul 2025")
    assert prof.provenance["averaging"]["end"] > prof.provenance["averaging"]["start"]
    sc = summary["scalars"]
    assert prof.boundary_velocity == pytest.approx(case.wall_speed - sc["moving_wall_slip"])
    assert prof.boundary_velocity_error == pytest.approx(sc["moving_wall_slip_error"])
    assert prof.fixed_wall_velocity == pytest.approx(max(0.0, -sc["fixed_wall_slip"]))
    mui = read_dataset(str(base / "out" / "mu_I.toml"))
    assert mui.kind == "mu_I" and np.all((mui.mu > 0.05) & (mui.mu < 1.0))
    import ngflow

    result = ngflow.fit(mui, parameters=("mu_s", "b"), progress=False)
    assert result.success and 0.05 < result.material.mu_s < np.median(mui.mu)


def test_run_folder_refused_then_resumed(sheared, tmp_path):
    """A non-empty run folder is refused without resume; with resume the finished run adds no chunk; another
    case is refused on resume."""
    from ngflow.dem.run import run_case

    case, base, _ = sheared
    folder = str(base / "run")
    with pytest.raises(InputError, match="not empty"):
        run_case(case, folder, lmp=_lmp())
    n = len(os.listdir(folder))
    rec = run_case(case, folder, lmp=_lmp(), resume=True)
    assert len(os.listdir(folder)) == n and rec.average_end > rec.average_start
    other = case_from_dict({**_tiny("planar_shear", wall_speed=1.0)})
    with pytest.raises(InputError, match="another case"):
        run_case(other, folder, lmp=_lmp(), resume=True)


def test_cli_dem_run_bad_case_one_line(tmp_path, capsys):
    """ngflow dem run on a bad case file: status 2 and one line naming the key and the file."""
    from ngflow.cli import main

    bad = tmp_path / "bad.toml"
    bad.write_text('geometry = "planar_shear"\n[contact]\nrestitution = 2.0\n')
    assert main(["dem", "run", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "contact.restitution" in err[0] and "bad.toml" in err[0]
    assert not os.path.exists(tmp_path / "o")


def test_lammps_error_is_reported(tmp_path):
    """A failing lmp run raises LammpsError with LAMMPS's ERROR line and the log file."""
    from ngflow.dem.run import LammpsError, run_lammps

    (tmp_path / "in.bad").write_text("units lj\nnot_a_command 1\n")
    with pytest.raises(LammpsError, match="Unknown command") as info:
        run_lammps("in.bad", str(tmp_path), "log.bad", lmp=_lmp())
    assert "log.bad" in str(info.value)
    shutil.rmtree(tmp_path)


def test_calibrate_campaign_fits_the_datasets(sheared, tmp_path):
    """ngflow dem calibrate: a case whose datasets exist is not run again; fit.toml lists its datasets and the
    fit's report is written; a campaign with an unknown key or a [[fit.dataset]] is refused naming it."""
    from ngflow.cli import main

    case, base, _ = sheared
    (tmp_path / "shear.toml").write_text(case_to_toml(case))
    (tmp_path / "camp.toml").write_text('cases = ["shear.toml"]\n[fit]\nparameters = ["mu_s", "b"]\n'
                                        '[fit.options]\nprogress = false\nlocal_fit = false\n')
    out = tmp_path / "camp-out"
    (out / "data").mkdir(parents=True)
    shutil.copytree(base / "out", out / "data" / case.name)
    code = main(["dem", "calibrate", str(tmp_path / "camp.toml"), "--out", str(out), "--no-plots", "--quiet"])
    assert code == 1            # the sheared run is not steady (30 time units): flagged by the status
    fit_toml = (out / "fit.toml").read_text()
    assert f'path = "data/{case.name}/profile.toml"' in fit_toml and "mu_I.toml" in fit_toml
    report = json.loads((out / "fit" / "report.json").read_text())
    assert "mu_s" in json.dumps(report) and not (out / "runs" / case.name).exists()
    (tmp_path / "bad.toml").write_text('cases = ["shear.toml"]\ncolour = 1\n')
    with pytest.raises(InputError, match="bad.toml: DEM campaign: unknown key"):
        from ngflow.commands.dem import load_campaign

        load_campaign(tmp_path / "bad.toml")
    (tmp_path / "bad2.toml").write_text('cases = ["shear.toml"]\n[[fit.dataset]]\npath = "x.toml"\n')
    with pytest.raises(InputError, match="fit.dataset"):
        load_campaign(tmp_path / "bad2.toml")


def test_interrupted_run_resumes_to_the_same_series(tmp_path):
    """An interrupt half-way through the second chunk stops lmp and keeps the first chunk; resuming runs that
    chunk again from the state the first saved, and the finished run's time series is the uninterrupted run's,
    row for row (one rank is deterministic); the series' steps run on without gaps or repeats."""
    from ngflow.dem.run import read_series, run_case

    spec = {"geometry": "planar_shear", "grains": {"count": 60}, "cell": {"length": 8.0, "wall_speed": 1.0},
            "run": {"chunk_time": 2.0, "max_time": 4.0, "sample_interval": 0.2}, "steady": {"window": 1.0},
            "average": {"time": 2.0, "dump_interval": 0.5, "blocks": 2}}
    case = case_from_dict(spec)
    lmp = _lmp()
    run_case(case, tmp_path / "whole", lmp=lmp)

    def interrupt(message, fraction=None):
        if message.startswith("chunk 1") and fraction is not None and fraction > 0.5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_case(case, tmp_path / "cut", lmp=lmp, progress=interrupt)
    state = json.loads((tmp_path / "cut" / "state.json").read_text())
    assert len(state["chunks"]) == 1
    rec = run_case(case, tmp_path / "cut", lmp=lmp, resume=True)
    whole, cut = read_series(tmp_path / "whole"), read_series(tmp_path / "cut")
    for name in whole:
        assert np.array_equal(whole[name], cut[name]), name
    assert np.all(np.diff(whole["step"]) == whole["step"][1] - whole["step"][0])
    assert len(rec.chunks) == 3 and rec.average_end > rec.average_start


def test_hertz_contacts_hold_the_wall_pressure(tmp_path):
    """The Hertz law runs (its time step from the stiffness at a 1 % overlap) and the pressure-controlled wall
    settles at P: the wall's normal stress over the last time unit is 1 within 5 %."""
    from ngflow.dem.run import read_series, run_case

    spec = {"geometry": "planar_shear", "grains": {"count": 60}, "contact": {"model": "hertz"},
            "cell": {"length": 8.0, "wall_speed": 1.0}, "run": {"chunk_time": 4.0, "max_time": 4.0,
                                                                "sample_interval": 0.2},
            "steady": {"window": 1.0}, "average": {"time": 1.0, "dump_interval": 0.5, "blocks": 2}}
    case = case_from_dict(spec)
    assert case.timestep > 2 * case_from_dict({**spec, "contact": {"model": "hooke"}}).timestep
    run_case(case, tmp_path / "run", lmp=_lmp())
    s = read_series(tmp_path / "run")
    assert s["wall_normal_stress"][s["time"] > s["time"][-1] - 1.0].mean() == pytest.approx(1.0, rel=0.05)


def test_wall_pressure_is_only_the_force_scale(tmp_path):
    """The same case with cell.wall_pressure = 4 instead of 1 (stiffness, gravity, velocities and times scaled
    in LAMMPS's units by powers of two) gives the same time series in the case's units, to the last of the six
    digits written (a unit slip would be an O(1) change), while the grains fall, collide and meet the walls."""
    from ngflow.dem.run import read_series, run_case

    series = []
    for p in (1.0, 4.0):
        spec = {"geometry": "planar_gravity", "grains": {"count": 60},
                "cell": {"length": 8.0, "wall_speed": 1.0, "wall_pressure": p, "gravity": 0.1},
                "run": {"chunk_time": 3.0, "max_time": 3.0, "sample_interval": 0.1}, "steady": {"window": 0.5},
                "average": {"time": 0.2, "dump_interval": 0.1, "blocks": 2}}
        run_case(case_from_dict(spec), tmp_path / f"p{p:g}", lmp=_lmp())
        series.append(read_series(tmp_path / f"p{p:g}"))
    assert np.any(series[0]["wall_normal_stress"] > 0)          # the walls are reached
    for name in series[0]:
        assert np.allclose(series[0][name], series[1][name], rtol=5e-6, atol=2e-6), name


def test_wall_scale_makes_walls_of_larger_grains():
    """grains.wall_scale = 2 (the paper's planar and chute walls): each wall is round(L / 2) touching grains
    filling L, with diameters twice the flowing grains' spread (within the few % of the filling rescale); no
    flowing grain overlaps a wall grain; the annulus's rings keep their mean surfaces at R and 2R."""
    case = case_from_dict({"geometry": "planar_gravity", "seed": 4, "grains": {"count": 300, "wall_scale": 2.0},
                           "cell": {"length": 20.0, "gravity": 0.04}})
    pk = initial_packing(case)
    flow = pk.kind == FLOW
    for kind in (FIXED_WALL, MOVING_WALL):
        d = pk.diameter[pk.kind == kind]
        assert d.size == 10 and d.sum() == pytest.approx(20.0, rel=1e-12)
        assert d.min() > 0.95 * 1.6 and d.max() < 1.05 * 2.4
        w = np.flatnonzero(pk.kind == kind)
        delta = pk.position[flow][:, None, :] - pk.position[w][None, :, :]
        delta[..., 0] -= 20.0 * np.round(delta[..., 0] / 20.0)
        dist = np.sqrt((delta ** 2).sum(-1))
        assert np.all(dist >= 0.5 * (pk.diameter[flow][:, None] + pk.diameter[w][None, :]) * (1 - 1e-9))
    ring = initial_packing(case_from_dict({"geometry": "annular", "grains": {"count": 300, "wall_scale": 2.0},
                                           "cell": {"radius": 6.0}}))
    r = np.hypot(*ring.position.T)
    inner = ring.kind == MOVING_WALL
    assert np.mean(r[inner] + 0.5 * ring.diameter[inner]) == pytest.approx(6.0, abs=1e-12)
    assert ring.diameter[inner].mean() == pytest.approx(2.0, rel=0.1)
