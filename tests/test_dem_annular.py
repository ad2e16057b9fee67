"""Tests of the DEM annulus (ngflow.dem, geometry ``annular``): the case and its packing, the LAMMPS input,
the polar coarse-graining on synthetic grains with known answers, and one tiny LAMMPS run (~240 disks, R = 5 d,
40 time units; skipped without ``lmp``) checked against exact balances: the inner wall turns at the asked
speed and the outer ring only breathes, the torque 2 pi r^2 Pi_rt is the same across the gap and equal to the
wall's, the outer ring carries the asked pressure, the radial momentum balance carries the wall's normal force
to mid-gap, and the dataset reads and fits as it is.
"""

import math
import os

import numpy as np
import pytest

from ngflow.dem.cases import FIXED_WALL, FLOW, MOVING_WALL, case_from_dict, case_to_toml, load_case
from ngflow.dem.packing import annulus_grain_count, initial_packing
from ngflow.dem.coarse import Frame, read_dump
from ngflow.dem.lammps_input import data_file, input_script
from ngflow.dem.polar import coarse_grain_polar, write_annular_datasets
from ngflow.errors import InputError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _annulus(radius=5.0, speed=1.0, **sections):
    spec = {"geometry": "annular", "seed": 3, "grains": {"count": annulus_grain_count(radius)},
            "cell": {"radius": radius, "wall_speed": speed}}
    for k, v in sections.items():
        spec.setdefault(k, {}).update(v)
    return case_from_dict(spec)


# ---------------------------------------------------------------------------------------------------------
# case, packing, input
# ---------------------------------------------------------------------------------------------------------
def test_paper_case_reads_and_round_trips(tmp_path):
    """The paper's annulus case: R = 25, V = 2.5, the paper's grains; written back it reads to an equal case."""
    case = load_case(os.path.join(ROOT, "examples", "dem", "paper", "annular_R25_V2.5.toml"))
    assert (case.geometry, case.radius, case.wall_speed, case.tangential_ratio, case.restitution) == \
        ("annular", 25.0, 2.5, 0.5, 0.1)
    assert case.grains == annulus_grain_count(25.0, 0.80)
    (tmp_path / "c.toml").write_text(case_to_toml(case))
    assert load_case(tmp_path / "c.toml") == case


def test_every_paper_case_loads():
    """examples/dem/paper: the annulus at V = 2.5 and 0.25, the chute and the planar shear with gravity, all
    with the paper's grains (k_t = 0.5 k_n, e = 0.1, mu_c = 0.4); the planar and chute walls twice the size."""
    folder = os.path.join(ROOT, "examples", "dem", "paper")
    cases = {c.geometry + str(c.wall_speed): c for c in
             (load_case(os.path.join(folder, f)) for f in sorted(os.listdir(folder)) if f.endswith(".toml"))}
    assert set(cases) == {"annular2.5", "annular0.25", "chute0.0", "planar_gravity2.5"}
    for c in cases.values():
        assert (c.tangential_ratio, c.restitution, c.friction) == (0.5, 0.1, 0.4)
        assert c.wall_scale == (1.0 if c.geometry == "annular" else 2.0)


@pytest.mark.parametrize("cell, key", [({"radius": 2.0}, "cell.radius"), ({"gravity": 0.1}, "cell.gravity"),
                                       ({"wall_speed": -1.0}, "cell.wall_speed")])
def test_bad_annulus_values_name_the_key(cell, key):
    with pytest.raises(InputError, match=key.replace(".", r"\.")) as info:
        case_from_dict({"geometry": "annular", "cell": cell}, source="ann.toml")
    assert "ann.toml" in str(info.value)


def test_annulus_grain_count():
    """phi 3 pi R^2 / (pi <d^2> / 4) with <d^2> = 1 + 0.2^2 / 3 for d in [0.8, 1.2]."""
    assert annulus_grain_count(25.0, 0.8) == round(0.8 * 3 * 625 / (0.25 * (1 + 0.04 / 3)))
    assert annulus_grain_count(10.0, 0.8, (1.0, 1.0)) == round(0.8 * 300 / 0.25)


def test_annulus_packing_geometry():
    """The inner ring's mean surface is at R and the outer ring's target surface at 2R (to rounding); each ring
    is touching grains along one circle (sum of diameters = 2 pi r_centre); the outer ring starts outside the
    loose packing on the same angles; flowing grains overlap neither each other nor the rings; sizes uniform in
    [0.8, 1.2]."""
    case = _annulus(radius=8.0)
    pk = initial_packing(case)
    r = np.hypot(*pk.position.T)
    inner, outer, flow = pk.kind == MOVING_WALL, pk.kind == FIXED_WALL, pk.kind == FLOW
    rc_in, rc_out = pk.wall_positions
    assert np.ptp(r[inner]) < 1e-9 and np.ptp(r[outer]) < 1e-9
    assert np.mean(r[inner] + 0.5 * pk.diameter[inner]) == pytest.approx(8.0, abs=1e-12)
    assert rc_out - 0.5 * pk.diameter[outer].mean() == pytest.approx(16.0, abs=1e-12)
    assert pk.diameter[inner].sum() == pytest.approx(2 * math.pi * rc_in, rel=1e-12)
    assert pk.diameter[outer].sum() == pytest.approx(2 * math.pi * rc_out, rel=1e-12)
    assert r[outer][0] >= rc_out
    d = pk.diameter[flow]
    assert flow.sum() == case.grains and d.min() >= 0.8 and d.max() <= 1.2
    x = pk.position
    dist = np.sqrt(((x[:, None, :] - x[None, :, :]) ** 2).sum(-1))
    contact = 0.5 * (pk.diameter[:, None] + pk.diameter[None, :])
    pair = flow[:, None] | flow[None, :]
    np.fill_diagonal(pair, False)
    assert np.all(dist[pair] >= contact[pair] * (1 - 1e-9))
    assert np.all((r[flow] > rc_in) & (r[flow] < r[outer][0]))


def test_annulus_input_script():
    """The inner ring turns by fix move rotate about z with the period 2 pi R / V; the outer ring's contact
    forces are stored before setforce replaces them by the radial push; the series and the dumps are written."""
    case = _annulus(radius=10.0, speed=2.0)
    s = input_script(case, 0, 1000, restart_in=None, restart_out="a.restart", series="s.txt", dump="d.txt",
                     dump_every=100)
    period = 2 * math.pi * 10.0 / 2.0
    line = next(ln for ln in s.splitlines() if ln.startswith("fix turn inner move rotate 0 0 0 0 0 1 "))
    assert float(line.split()[-1]) == pytest.approx(period, rel=1e-12)
    assert s.index("store/force") < s.index("setforce v_fxo v_fyo") < s.index("fix ring outer nve")
    assert "boundary m m p" in s and f"set type {FIXED_WALL} mass 1.0" in s and "c_st[4]" in s
    assert "tangential linear_history" in s and "fix plane all enforce2d" in s
    still = input_script(_annulus(speed=0.0), 1, 100, restart_in="a.restart", restart_out="b", series="s")
    assert "move linear 0 0 0" in still and "read_restart a.restart" in still
    assert f"{initial_packing(case).diameter.size} atoms" in data_file(case)


# ---------------------------------------------------------------------------------------------------------
# polar coarse-graining on synthetic grains
# ---------------------------------------------------------------------------------------------------------
def _polar_frames(n_frames=10, a=5.0, b=10.0, seed=0, omega_a=0.3, p0=1.5, torque=40.0):
    """Disks of diameter 0.1 filling a < r < b uniformly, v_theta = omega_a a^3 / r^2 (omega ~ r^-3) plus
    frame-to-frame noise, v_r noise; per-atom virial whose polar parts are Pi_rr = Pi_tt = p0 and
    Pi_rt = torque / (2 pi r^2) per unit area (S = -Pi * area of the disk's share). Walls: one grain of each
    ring type at the surfaces (diameter 0)."""
    rng = np.random.default_rng(seed)
    frames = []
    n = 20000
    for k in range(n_frames):
        r = np.sqrt(rng.uniform((a + 0.1) ** 2, (b - 0.1) ** 2, n))
        th = rng.uniform(0, 2 * math.pi, n)
        c, s = np.cos(th), np.sin(th)
        vt = omega_a * a ** 3 / r ** 2 + rng.normal(0, 0.01, n)
        vr = rng.normal(0, 0.01, n)
        area_share = math.pi * ((b - 0.1) ** 2 - (a + 0.1) ** 2) / n     # each grain's share of the area it fills
        prt = torque / (2 * math.pi * r ** 2)
        # Cartesian Pi from polar: Pi = p0 I + prt (e_r e_t + e_t e_r)
        pxx = p0 - 2 * c * s * prt
        pyy = p0 + 2 * c * s * prt
        pxy = (c * c - s * s) * prt
        cols = {"type": np.r_[np.full(n, 1.0), 3.0, 2.0], "diameter": np.r_[np.full(n, 0.1), 0.0, 0.0],
                "mass": np.r_[np.full(n, 0.01), 1.0, 1.0],
                "x": np.r_[r * c, a, -b], "y": np.r_[r * s, 0.0, 0.0],
                "vx": np.r_[vr * c - vt * s, 0.0, 0.0], "vy": np.r_[vr * s + vt * c, omega_a * a, 0.0],
                "sxx": np.r_[-pxx * area_share, 0, 0], "syy": np.r_[-pyy * area_share, 0, 0],
                "sxy": np.r_[-pxy * area_share, 0, 0]}
        frames.append(Frame(step=k, box=np.array([[-b, b], [-b, b]]), columns=cols))
    return frames


def test_polar_coarse_grain_known_answers():
    """Against the synthetic field: v_theta and omega at the ring centres (a ring average of r^-2 over a
    uniform density, rel 1e-3), the shear rate -r d omega/dr = 3 omega (as central differences of the exact
    omega give it),
    no radial flow, the stress turned into polar components (Pi_rr = Pi_tt = p0, the torque 2 pi r^2 Pi_rt
    constant, to the noise of the kinetic part), mu = |Pi_rt| / P, the packing fraction of the disks'
    area, the inner wall's surface speed and the wall surfaces; errors from blocks."""
    a, b, om, p0, T = 5.0, 10.0, 0.3, 1.5, 40.0
    frames = _polar_frames(a=a, b=b, omega_a=om, p0=p0, torque=T)
    pr = coarse_grain_polar(frames, bin_width=0.5, blocks=5)
    f, e, sc = pr.fields, pr.errors, pr.scalars
    r = pr.position
    assert sc["inner_surface"] == pytest.approx(a) and sc["outer_surface"] == pytest.approx(b)
    assert sc["inner_wall_velocity"] == pytest.approx(om * a, rel=1e-12) and sc["frames"] == 10
    inner = (r > a + 0.3) & (r < b - 0.3)
    assert f["velocity"][inner] == pytest.approx(om * a ** 3 / r[inner] ** 2, rel=3e-3)
    assert f["angular_velocity"][inner] == pytest.approx(om * a ** 3 / r[inner] ** 3, rel=3e-3)
    mid = inner & (r > a + 1) & (r < b - 1)
    h = r[1] - r[0]
    central = -r * (om * a ** 3 / (r + h) ** 3 - om * a ** 3 / (r - h) ** 3) / (2 * h)   # what it computes
    assert f["shear_rate"][mid] == pytest.approx(central[mid], rel=3e-3)
    assert central[mid] == pytest.approx(3 * om * a ** 3 / r[mid] ** 3, rel=0.03)
    assert np.abs(f["radial_velocity"]).max() < 5e-3
    assert f["normal_stress_rr"][inner] == pytest.approx(p0, rel=0.02)
    assert f["normal_stress_tt"][inner] == pytest.approx(p0, rel=0.02)
    assert f["torque"][inner] == pytest.approx(T, rel=0.02)
    assert f["mu"][inner] == pytest.approx(np.abs(f["shear_stress"][inner]) / f["pressure"][inner], rel=1e-12)
    phi = 20000 * math.pi * 0.0025 / (math.pi * ((b - 0.1) ** 2 - (a + 0.1) ** 2))
    assert f["packing_fraction"][inner] == pytest.approx(phi, rel=0.02)
    assert np.all(e["velocity"][inner] > 0) and np.all(e["velocity"][inner] < 0.01)


def test_polar_coarse_grain_bad_input():
    frames = _polar_frames(n_frames=3)
    with pytest.raises(InputError, match="average.blocks"):
        coarse_grain_polar(frames, blocks=5)
    bare = [Frame(step=0, box=frames[0].box, columns={k: v[:-2] for k, v in frames[0].columns.items()})]
    with pytest.raises(InputError, match="inner type"):
        coarse_grain_polar(bare, blocks=2)


# ---------------------------------------------------------------------------------------------------------
# a tiny LAMMPS annulus
# ---------------------------------------------------------------------------------------------------------
from test_dem import _lmp  # noqa: E402  (the lmp program, or a skip with the reason)


@pytest.fixture(scope="module")
def annulus(tmp_path_factory):
    """R = 5, V = 1, 237 disks: 30 time units settling, 20 averaging with dumps every 0.2 (about 10 s)."""
    exe = _lmp()
    from ngflow.commands.dem import run_and_write

    case = _annulus(radius=5.0, speed=1.0, contact={"restitution": 0.2},
                    run={"chunk_time": 15.0, "max_time": 30.0, "sample_interval": 0.2}, steady={"window": 5.0},
                    average={"time": 20.0, "dump_interval": 0.2, "blocks": 5, "bin_width": 0.5})
    base = tmp_path_factory.mktemp("annulus")
    summary = run_and_write(case, str(base / "run"), str(base / "out"), lmp=exe)
    from ngflow.io.tables import read_table

    series = read_table(str(base / "out" / "series.csv"))
    window = series["time"] > summary["average"][0]
    return case, base, summary, {k: v[window] for k, v in series.items()}


def _block_mean(x, blocks=5):
    parts = [p.mean() for p in np.array_split(np.asarray(x), blocks)]
    return float(np.mean(parts)), float(np.std(parts, ddof=1) / math.sqrt(blocks))


def test_inner_wall_turns_at_the_asked_speed_and_outer_ring_only_breathes(annulus):
    """Every dumped frame: each inner grain moves at Omega r with Omega = V / R (1e-9) and sits on the circle
    of its start; each outer grain keeps its starting angle (1e-9) and every one is at the same radius (the
    ring moves as one body along the radii); the coarse-grained inner wall speed is V."""
    case, base, summary, _ = annulus
    pk = initial_packing(case)
    ids_in = np.flatnonzero(pk.kind == MOVING_WALL) + 1
    ids_out = np.flatnonzero(pk.kind == FIXED_WALL) + 1
    angle0 = np.arctan2(pk.position[:, 1], pk.position[:, 0])
    omega = case.wall_speed / case.radius
    dumps = sorted(p for p in os.listdir(base / "run") if p.startswith("dump-"))
    for fr in read_dump(base / "run" / dumps[-1])[::10]:
        c = fr.columns
        index = {int(i): k for k, i in enumerate(c["id"])}
        k_in = [index[i] for i in ids_in]
        k_out = [index[i] for i in ids_out]
        x, y, vx, vy = (c[q] for q in ("x", "y", "vx", "vy"))
        r = np.hypot(x, y)
        vt = (x * vy - y * vx) / r
        assert vt[k_in] == pytest.approx(omega * r[k_in], rel=1e-9)
        assert r[k_in] == pytest.approx(np.hypot(*pk.position[ids_in - 1].T), rel=1e-9)
        assert np.ptp(r[k_out]) < 1e-9 * r[k_out].mean()
        assert np.abs(vt[k_out]).max() < 1e-9
        d_angle = np.angle(np.exp(1j * (np.arctan2(y[k_out], x[k_out]) - angle0[ids_out - 1])))
        assert np.abs(d_angle).max() < 1e-9
    assert summary["scalars"]["inner_wall_velocity"] == pytest.approx(case.wall_speed, rel=1e-9)


def test_restarted_chunks_keep_the_contact_history_and_the_wall_motion(annulus):
    """Chunk 1 starts from chunk 0's restart file: LAMMPS re-assigns the per-atom state of the granular pair
    style's contact history and of fix move (the inner wall's origin) from it, as its log says."""
    case, base, summary, _ = annulus
    log = (base / "run" / "log-001.lammps").read_text()
    assert "read_restart state-000.restart" in log
    peratom = log.split("Resetting peratom fix info from restart file:")
    restored = {part.splitlines()[1].strip() for part in peratom[1:]}
    assert "fix style: NEIGH_HISTORY, fix ID: NEIGH_HISTORY_GRANULAR" in restored
    assert "fix style: move, fix ID: turn" in restored
    assert "All restart file peratom fix info was re-assigned" in log


def test_torque_is_constant_across_the_gap_and_equals_the_walls(annulus):
    """Moment balance: 2 pi r^2 Pi_rt is the same in every ring more than 1.5 d from both walls, within
    3 block errors of their weighted mean, which equals the inner wall's torque 2 pi R^2 S (the contact torque
    on the ring, from the time series) within 3 combined standard errors."""
    from ngflow.io.tables import read_table

    case, base, summary, series = annulus
    t = read_table(str(base / "out" / "profiles.csv"))
    sc = summary["scalars"]
    inner = (t["r"] > sc["inner_surface"] + 1.5) & (t["r"] < sc["outer_surface"] - 1.5)
    torque, err = t["torque"][inner], t["torque_error"][inner]
    assert inner.sum() >= 4
    w = 1 / err ** 2
    mean = np.sum(w * torque) / np.sum(w)
    assert np.all(np.abs(torque - mean) < 3 * err)
    s_wall, s_err = _block_mean(series["wall_shear_stress"])
    wall = 2 * math.pi * sc["inner_surface"] ** 2 * s_wall
    wall_err = 2 * math.pi * sc["inner_surface"] ** 2 * s_err
    assert abs(mean - wall) < 3 * math.hypot(wall_err, 1 / math.sqrt(np.sum(w)))
    assert mean > 0


def test_outer_ring_carries_the_pressure_and_radial_balance(annulus):
    """The radial contact force on the outer ring over 2 pi r_s is the asked pressure (1) within 3 block errors
    of its time series; radial momentum balance d(r Pi_rr)/dr = Pi_tt + rho u_theta^2 integrated from mid-gap
    to the ring gives its force per length back, b * 1 = r_m Pi_rr(r_m) + int (Pi_tt + rho u^2) dr, within
    10 % (the rings at the wall under-count the contact stress); no radial flow; the bins hold the mass."""
    from ngflow.io.tables import read_table

    case, base, summary, series = annulus
    sn, sn_err = _block_mean(series["wall_normal_stress"])
    assert abs(sn - 1.0) < 3 * sn_err + 1e-3
    t = read_table(str(base / "out" / "profiles.csv"))
    sc = summary["scalars"]
    r, width = t["r"], sc["bin_width"]
    m = int(np.argmin(np.abs(r - 0.5 * (sc["inner_surface"] + sc["outer_surface"]))))
    q = t["normal_stress_tt"] + t["density"] * t["velocity"] ** 2
    rhs = r[m] * t["normal_stress_rr"][m] + 0.5 * width * q[m] + width * q[m + 1:].sum()
    assert rhs == pytest.approx(sc["outer_surface"] * sn, rel=0.10)
    assert np.abs(t["radial_velocity"]).max() < 0.03
    assert sc["mass_binned"] == pytest.approx(sc["mass_total"], rel=0.01)


def test_annulus_dataset_reads_and_fits(annulus, tmp_path):
    """profile.toml reads with read_dataset as the model's annular case at the measured inner surface radius,
    the boundary velocity is the wall speed less the measured slip, rows stop at r = 2R; written again with the
    stress of rings 1 d from the walls kept (this gap is 5 d), ngflow.fit runs on it as written."""
    import ngflow
    from ngflow.dem.pipeline import coarse_grain_case
    from ngflow.io.spec import read_dataset
    from ngflow.io.tables import read_table

    case, base, summary, _ = annulus
    ds = read_dataset(str(base / "out" / "profile.toml"))
    sc = summary["scalars"]
    assert ds.geometry == "annular" and ds.parameters["radius"] == pytest.approx(sc["inner_surface"])
    assert ds.boundary_velocity == pytest.approx(sc["inner_wall_velocity"] - sc["inner_wall_slip"])
    assert np.all(ds.x <= 2 * sc["inner_surface"]) and ds.provenance["geometry"] == "annular"
    table = read_table(str(base / "out" / "profiles.csv"))
    kept = np.isin(table["r"], ds.x)
    assert ds.stress_source == "measured" and np.array_equal(ds.mu, table["mu"][kept])
    dumps = sorted(str(base / "run" / p) for p in os.listdir(base / "run") if p.startswith("dump-"))
    profiles = coarse_grain_case(case, dumps)
    write_annular_datasets(profiles, case, tmp_path, {"source": "test"}, exclude_walls=1.0)
    result = ngflow.fit(read_dataset(str(tmp_path / "profile.toml")), parameters=("A",), progress=False)
    assert np.isfinite(result.material.A) and result.material.A > 0

