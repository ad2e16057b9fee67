"""Tests of the 3D DEM annulus (``geometry = "annular"``, ``dimension = 3``: a cylindrical Couette cell of
spheres, periodic along z; ngflow.dem.cylindrical): the case and its packing, the LAMMPS input, the
coarse-graining in cylindrical shells on synthetic spheres with known answers, and one tiny LAMMPS run (498
spheres, R = 4 d, W = 3 d, 8 + 8 time units; skipped without ``lmp``) checked against exact balances: the
inner cylinder turns at the asked speed and the outer one only breathes along its radii, the torque
2 pi r^2 W Pi_rt is the same across the gap and equal to the inner wall's, the outer cylinder carries the
asked pressure and the radial momentum balance carries it to mid-gap, and the dataset reads and fits as it is.
"""

import math
import os

import numpy as np
import pytest
from scipy import stats
from scipy.spatial import cKDTree

from ngflow.dem.cases import FIXED_WALL, FLOW, MOVING_WALL, case_from_dict, case_to_toml, load_case
from ngflow.dem.packing import annulus_grain_count, initial_packing
from ngflow.dem.coarse import Frame, read_dump
from ngflow.dem.cylindrical import cylinder_wall, wall_hole_diameter
from ngflow.dem.lammps_input import data_file, input_script
from ngflow.dem.polar import coarse_grain_polar, write_annular_datasets
from ngflow.errors import InputError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _annulus3d(radius=4.0, width=3.0, speed=1.0, **sections):
    spec = {"geometry": "annular", "dimension": 3, "seed": 3,
            "grains": {"count": annulus_grain_count(radius, width=width)},
            "cell": {"radius": radius, "width": width, "wall_speed": speed}}
    for k, v in sections.items():
        spec.setdefault(k, {}).update(v)
    return case_from_dict(spec)


# ---------------------------------------------------------------------------------------------------------
# case, packing, input
# ---------------------------------------------------------------------------------------------------------
def test_case_round_trip_and_grain_count(tmp_path):
    """A 3D annulus writes and reads back equal, with the 3D units; the count that fills R <= r <= 2R over W
    at phi is phi 3 pi R^2 W / (pi <d^3> / 6) with <d^3> = (1.2^4 - 0.8^4) / 1.6; bad widths name the key."""
    case = _annulus3d()
    text = case_to_toml(case)
    assert "sqrt(P/rho_s)" in text and "dimension = 3" in text and 'geometry = "annular"' in text
    (tmp_path / "c.toml").write_text(text)
    assert load_case(tmp_path / "c.toml") == case
    mean_d3 = (1.2 ** 4 - 0.8 ** 4) / 1.6
    assert annulus_grain_count(4.0, width=3.0) == round(0.6 * 3 * 16 * 3 / (mean_d3 / 6))
    assert annulus_grain_count(10.0, 0.62, (1.0, 1.0), width=5.0) == round(0.62 * 3 * 100 * 5 * 6)
    assert annulus_grain_count(25.0) == annulus_grain_count(25.0, 0.8)      # 2D unchanged
    with pytest.raises(InputError, match=r"cell\.width") as info:
        case_from_dict({"geometry": "annular", "dimension": 3, "cell": {"width": 2.0}}, source="a3.toml")
    assert "a3.toml" in str(info.value)


@pytest.mark.parametrize("radius, width", [(4.0, 3.0), (10.0, 5.0)])
def test_cylindrical_packing_geometry(radius, width):
    """Each cylinder is glued spheres at one centre radius, an even number of z layers filling the period W
    (every other layer turned half a pitch), the inner one's mean surface at R and the outer one's target
    surface at 2R to 1e-12, wall diameters uniform in [0.8, 1.2] times the larger pitch; the outer cylinder
    starts outside the loose packing, where the hole of its stretched grid is smaller than the smallest
    flowing sphere; flowing diameters uniform in [0.8, 1.2] (Kolmogorov-Smirnov p > 1e-3, the count asked);
    no flowing sphere overlaps another or a wall sphere (z periodic); 0 <= z < W and the box's z is [0, W]."""
    case = _annulus3d(radius, width)
    pk = initial_packing(case)
    assert pk.position.shape == (pk.diameter.size, 3)
    assert pk.box[2] == pytest.approx([0.0, width], abs=0)
    r = np.hypot(pk.position[:, 0], pk.position[:, 1])
    z = pk.position[:, 2]
    inner, outer, flow = pk.kind == MOVING_WALL, pk.kind == FIXED_WALL, pk.kind == FLOW
    rc_in, rc_out = pk.wall_positions
    assert np.ptp(r[inner]) < 1e-9 and np.ptp(r[outer]) < 1e-9 and r[inner][0] == pytest.approx(rc_in)
    assert np.mean(r[inner] + 0.5 * pk.diameter[inner]) == pytest.approx(radius, abs=1e-12)
    assert rc_out - 0.5 * pk.diameter[outer].mean() == pytest.approx(2 * radius, abs=1e-12)
    for wall, rc in ((inner, rc_in), (outer, rc_out)):
        layers = np.unique(np.round(z[wall], 9))
        n_z, n_t = layers.size, wall.sum() // layers.size
        assert n_z % 2 == 0 and n_z * n_t == wall.sum()
        assert np.diff(layers) == pytest.approx(width / n_z) and layers[0] == pytest.approx(0.5 * width / n_z)
        pitch = max(2 * math.pi * rc / n_t, width / n_z)
        assert pk.diameter[wall].min() >= 0.8 * pitch - 1e-12 and pk.diameter[wall].max() <= 1.2 * pitch + 1e-12
        th = np.arctan2(pk.position[wall, 1], pk.position[wall, 0])
        first = np.sort(np.mod(th[np.isclose(z[wall], layers[0])], 2 * math.pi))[0]
        second = np.sort(np.mod(th[np.isclose(z[wall], layers[1])], 2 * math.pi))[0]
        assert second - first == pytest.approx(math.pi / n_t, rel=1e-9)       # the stagger
    n_out = outer.sum() // np.unique(np.round(z[outer], 9)).size
    hole = wall_hole_diameter(r[outer][0], n_out, width / np.unique(np.round(z[outer], 9)).size,
                              pk.diameter[outer].min())
    assert r[outer][0] > rc_out and hole < 0.8
    d = pk.diameter[flow]
    assert flow.sum() == case.grains and d.min() >= 0.8 and d.max() <= 1.2
    assert stats.kstest(d, stats.uniform(loc=0.8, scale=0.4).cdf).pvalue > 1e-3
    shifted = pk.position - [pk.box[0, 0], pk.box[1, 0], 0.0]
    tree = cKDTree(shifted, boxsize=[2 * np.ptp(pk.box[0]), 2 * np.ptp(pk.box[1]), width])   # periodic in z only
    i, j = tree.query_pairs(pk.diameter.max(), output_type="ndarray").T
    pair = flow[i] | flow[j]
    delta = shifted[i[pair]] - shifted[j[pair]]
    delta[:, 2] -= width * np.round(delta[:, 2] / width)
    contact = 0.5 * (pk.diameter[i[pair]] + pk.diameter[j[pair]])
    assert pair.sum() > 0 and np.all(np.sqrt((delta ** 2).sum(1)) >= contact * (1 - 1e-9))
    assert np.all((r[flow] > rc_in) & (r[flow] < r[outer][0])) and np.all((z >= 0) & (z < width))


def test_outer_wall_with_holes_is_refused():
    """A wide size spread (d in [0.5, 1.5]) makes the loose start so loose that the outer cylinder starts where
    its stretched grid has holes larger than the smallest flowing sphere: refused, naming the keys and file."""
    spec = {"geometry": "annular", "dimension": 3, "cell": {"radius": 4.0, "width": 3.0},
            "grains": {"count": annulus_grain_count(4.0, diameter_range=(0.5, 1.5), width=3.0),
                       "diameter_range": [0.5, 1.5]}}
    with pytest.raises(InputError, match=r"a3\.toml: grains\.wall_scale: .* holes of .*diameter_range"):
        initial_packing(case_from_dict(spec, source="a3.toml"))


def test_cylinder_wall_branches():
    """The mean surface is where it is asked on both branches of the pitch (theta or z the larger), for an
    outward and an inward facing wall."""
    rng = np.random.default_rng(0)
    for surface, side, width, scale in ((4.0, +1, 3.0, 1.0), (8.0, -1, 3.0, 1.0), (4.0, +1, 3.0, 2.0),
                                        (30.0, -1, 10.0, 1.5)):
        angle, z, d, rc, (pt, _) = cylinder_wall(rng, 0.8 * scale, 1.2 * scale, surface, side, width, scale)
        assert rc + side * 0.5 * d.mean() == pytest.approx(surface, abs=1e-12)
        assert pt == pytest.approx(2 * math.pi * rc / (angle.size / np.unique(z).size))


def test_input_script_3d_annulus():
    """dimension 3, spheres of density 1, nve/sphere without disc, no enforce2d; the outer cylinder gets
    (F_r - 2 pi r_s W P) / n along its radii and no force along z; the stresses of the series are per area
    2 pi r W; the inner cylinder turns at period 2 pi R / V; dumps carry z, vz and the zz, xz, yz virials."""
    case = _annulus3d(radius=5.0, width=4.0, speed=2.0)
    s = input_script(case, 0, 1000, restart_in=None, restart_out="a", series="s", dump="d", dump_every=100)
    assert "dimension 3" in s and "set type * density 1\n" in s and "fix integrate flow nve/sphere\n" in s
    assert "enforce2d" not in s and "boundary m m p" in s
    assert "variable fnet equal (c_fring-2*PI*v_rs*4)/count(outer)" in s
    assert "fix press outer setforce v_fxo v_fyo 0.0" in s
    assert "-c_torque/(2*PI*v_ri*v_ri)/4" in s and "c_fring/(2*PI*v_rs)/4" in s
    line = next(ln for ln in s.splitlines() if ln.startswith("fix turn inner move rotate 0 0 0 0 0 1 "))
    assert float(line.split()[-1]) == pytest.approx(2 * math.pi * 5.0 / 2.0, rel=1e-12)
    assert "x y z vx vy vz omegaz fx fy fz c_st[1] c_st[2] c_st[3] c_st[4] c_st[5] c_st[6]" in s
    text = data_file(case)
    assert "0 4 zlo zhi" in text and f"{initial_packing(case).diameter.size} atoms" in text


# ---------------------------------------------------------------------------------------------------------
# cylindrical coarse-graining on synthetic spheres
# ---------------------------------------------------------------------------------------------------------
def _shell_frames(n_frames=8, a=5.0, b=10.0, W=2.0, seed=0, omega_a=0.3, p0=1.5, p1=0.9, torque=40.0, q=0.2):
    """Spheres of diameter 0.1 filling a < r < b, 0 < z < W uniformly; v_theta = omega_a a^3 / r^2 plus noise,
    v_r, v_z noise; a per-atom virial whose cylindrical parts are Pi_rr = Pi_tt = p0, Pi_zz = p1,
    Pi_rt = torque / (2 pi r^2 W), Pi_rz = q, Pi_tz = 0 per volume. Walls: one grain of each type at the
    surfaces (diameter 0)."""
    rng = np.random.default_rng(seed)
    n = 20000
    share = math.pi * ((b - 0.1) ** 2 - (a + 0.1) ** 2) * W / n
    frames = []
    for k in range(n_frames):
        r = np.sqrt(rng.uniform((a + 0.1) ** 2, (b - 0.1) ** 2, n))
        th = rng.uniform(0, 2 * math.pi, n)
        c, s = np.cos(th), np.sin(th)
        vt = omega_a * a ** 3 / r ** 2 + rng.normal(0, 0.01, n)
        vr, vz = rng.normal(0, 0.01, n), rng.normal(0, 0.01, n)
        prt = torque / (2 * math.pi * r ** 2 * W)
        pxx, pyy, pxy = p0 - 2 * c * s * prt, p0 + 2 * c * s * prt, (c * c - s * s) * prt
        pxz, pyz = c * q, s * q
        cols = {"type": np.r_[np.full(n, 1.0), 3.0, 2.0], "diameter": np.r_[np.full(n, 0.1), 0.0, 0.0],
                "mass": np.r_[np.full(n, math.pi / 6e3), 1.0, 1.0],
                "x": np.r_[r * c, a, -b], "y": np.r_[r * s, 0.0, 0.0], "z": np.r_[rng.uniform(0, W, n), 0.5, 0.5],
                "vx": np.r_[vr * c - vt * s, 0.0, 0.0], "vy": np.r_[vr * s + vt * c, omega_a * a, 0.0],
                "vz": np.r_[vz, 0.0, 0.0]}
        for key, value in (("sxx", pxx), ("syy", pyy), ("sxy", pxy), ("szz", np.full(n, p1)), ("sxz", pxz),
                           ("syz", pyz)):
            cols[key] = np.r_[-value * share, 0.0, 0.0]
        frames.append(Frame(step=k, box=np.array([[-b, b], [-b, b], [0.0, W]]), columns=cols))
    return frames


def test_cylindrical_coarse_grain_known_answers():
    """Against the synthetic field: v_theta (rel 3e-3), no radial or axial flow, the stress turned into
    (r, theta, z) (Pi_rr = Pi_tt = p0, Pi_zz = p1, Pi_rz = q, Pi_tz = 0), P = (2 p0 + p1) / 3, the torque
    2 pi r^2 W Pi_rt constant and equal to the one imposed, mu = |Pi_rt| / P, I = |gamma_dot| / sqrt(P),
    the fluctuation from all three components (sqrt(3) x 0.01 and the mean flow's spread across a shell), the
    spheres' volume fraction; the 2D path on the same frames (rings without a z extent: sums per area, W
    times the stress) gives P = W (Pi_rr + Pi_tt) / 2, without Pi_zz, instead."""
    a, b, W, om, p0, p1, T, q = 5.0, 10.0, 2.0, 0.3, 1.5, 0.9, 40.0, 0.2
    frames = _shell_frames(a=a, b=b, W=W, omega_a=om, p0=p0, p1=p1, torque=T, q=q)
    pr = coarse_grain_polar(frames, bin_width=0.5, blocks=4, dimension=3)
    f, r = pr.fields, pr.position
    inner = (r > a + 0.3) & (r < b - 0.3)
    assert pr.scalars["width"] == W and pr.scalars["dimension"] == 3
    assert f["velocity"][inner] == pytest.approx(om * a ** 3 / r[inner] ** 2, rel=3e-3)
    assert np.abs(f["radial_velocity"]).max() < 5e-3 and np.abs(f["axial_velocity"]).max() < 5e-3
    for key, value in (("normal_stress_rr", p0), ("normal_stress_tt", p0), ("normal_stress_zz", p1),
                       ("stress_rz", q), ("pressure", (2 * p0 + p1) / 3), ("torque", T)):
        assert f[key][inner] == pytest.approx(value, rel=0.02), key
    assert np.abs(f["stress_tz"][inner]).max() < 0.01
    # the contact part alone: the imposed virial (the kinetic part, 0.01^2 rho, is 1e-6 of it)
    for key, value in (("contact_normal_stress_rr", p0), ("contact_normal_stress_zz", p1), ("contact_stress_rz", q)):
        assert f[key][inner] == pytest.approx(value, rel=0.02), key
    assert f["contact_shear_stress"][inner] == pytest.approx(T / (2 * math.pi * r[inner] ** 2 * W), rel=0.02)
    assert f["mu"][inner] == pytest.approx(np.abs(f["shear_stress"][inner]) / f["pressure"][inner], rel=1e-12)
    assert f["inertial_number"][inner] == pytest.approx(np.abs(f["shear_rate"][inner]) / np.sqrt(
        f["pressure"][inner]), rel=1e-12)
    h = r[1] - r[0]            # the mean flow's spread across a shell counts too: (h dv/dr)^2 / 12
    spread = (2 * om * a ** 3 / r[inner] ** 3 * h) ** 2 / 12
    assert f["fluctuation"][inner] == pytest.approx(np.sqrt(3 * 0.01 ** 2 + spread), rel=0.05)
    phi = 20000 * math.pi / 6e3 / (math.pi * ((b - 0.1) ** 2 - (a + 0.1) ** 2) * W)
    assert f["packing_fraction"][inner] == pytest.approx(phi, rel=0.03)
    flat = coarse_grain_polar(frames, bin_width=0.5, blocks=4)
    assert flat.fields["pressure"][inner] == pytest.approx(W * p0, rel=0.02)    # per area: W times the stress
    assert flat.fields["torque"][inner] == pytest.approx(T, rel=0.02)
    with pytest.raises(InputError, match="dimension"):
        coarse_grain_polar(frames, blocks=4, dimension=1)


# ---------------------------------------------------------------------------------------------------------
# a tiny LAMMPS cylindrical Couette cell
# ---------------------------------------------------------------------------------------------------------
from test_dem import _lmp  # noqa: E402  (the lmp program, or a skip with the reason)


@pytest.fixture(scope="module")
def annulus3d(tmp_path_factory):
    """R = 4, W = 3, V = 1, 498 spheres (798 atoms): 8 time units settling (the outer cylinder falls from
    r = 12.6 to about 8.2 in 5), 8 averaging with dumps every 0.2 (about 15 s)."""
    exe = _lmp()
    from ngflow.commands.dem import run_and_write
    from ngflow.io.tables import read_table

    case = _annulus3d(contact={"restitution": 0.2},
                      run={"chunk_time": 8.0, "max_time": 8.0, "sample_interval": 0.2}, steady={"window": 2.0},
                      average={"time": 8.0, "dump_interval": 0.2, "blocks": 5, "bin_width": 0.5})
    base = tmp_path_factory.mktemp("annulus3d")
    summary = run_and_write(case, str(base / "run"), str(base / "out"), lmp=exe)
    series = read_table(str(base / "out" / "series.csv"))
    window = series["time"] > summary["average"][0]
    return case, base, summary, {k: v[window] for k, v in series.items()}


def _block_mean(x, blocks=5):
    parts = [p.mean() for p in np.array_split(np.asarray(x), blocks)]
    return float(np.mean(parts)), float(np.std(parts, ddof=1) / math.sqrt(blocks))


def test_cylinders_move_as_asked(annulus3d):
    """Every dumped frame: each inner sphere moves at Omega r (Omega = V / R) along theta to 1e-9, with no
    radial or axial velocity, on its starting circle and height; each outer sphere keeps its starting angle
    and height (1e-9), all at one radius, v_theta = v_z = 0 (it breathes as one body and never turns); the
    coarse-grained inner wall speed is V."""
    case, base, summary, _ = annulus3d
    pk = initial_packing(case)
    ids_in = np.flatnonzero(pk.kind == MOVING_WALL) + 1
    ids_out = np.flatnonzero(pk.kind == FIXED_WALL) + 1
    angle0 = np.arctan2(pk.position[:, 1], pk.position[:, 0])
    omega = case.wall_speed / case.radius
    dumps = sorted(p for p in os.listdir(base / "run") if p.startswith("dump-"))
    for fr in read_dump(base / "run" / dumps[-1])[::8]:
        c = fr.columns
        index = {int(i): k for k, i in enumerate(c["id"])}
        k_in, k_out = [index[i] for i in ids_in], [index[i] for i in ids_out]
        x, y, z, vx, vy, vz = (c[q] for q in ("x", "y", "z", "vx", "vy", "vz"))
        r = np.hypot(x, y)
        vt, vr = (x * vy - y * vx) / r, (x * vx + y * vy) / r
        assert vt[k_in] == pytest.approx(omega * r[k_in], rel=1e-9)
        assert np.abs(vr[k_in]).max() < 1e-9 and np.abs(vz[k_in]).max() < 1e-12
        assert r[k_in] == pytest.approx(np.hypot(*pk.position[ids_in - 1, :2].T), rel=1e-9)
        assert z[k_in] == pytest.approx(pk.position[ids_in - 1, 2], abs=1e-9)
        assert np.ptp(r[k_out]) < 1e-9 * r[k_out].mean()
        assert np.abs(vt[k_out]).max() < 1e-9 and np.abs(vz[k_out]).max() < 1e-12
        assert z[k_out] == pytest.approx(pk.position[ids_out - 1, 2], abs=1e-9)
        d_angle = np.angle(np.exp(1j * (np.arctan2(y[k_out], x[k_out]) - angle0[ids_out - 1])))
        assert np.abs(d_angle).max() < 1e-9
    assert summary["scalars"]["inner_wall_velocity"] == pytest.approx(case.wall_speed, rel=1e-9)
    assert summary["scalars"]["width"] == case.width and summary["scalars"]["dimension"] == 3


def test_torque_is_constant_across_the_gap_and_equals_the_walls(annulus3d):
    """Moment balance about the axis: 2 pi r^2 W Pi_rt (the coarse-grained shear stress integrated around
    the shell and along z, times r) is the same in every shell more than 1.2 d from both walls (at least 3
    radii), within 3 block errors of their weighted mean, which equals the inner wall's torque
    2 pi R^2 W S (the contact torque on the cylinder, from the time series) within 3 combined errors."""
    from ngflow.io.tables import read_table

    case, base, summary, series = annulus3d
    t = read_table(str(base / "out" / "profiles.csv"))
    sc = summary["scalars"]
    inner = (t["r"] > sc["inner_surface"] + 1.2) & (t["r"] < sc["outer_surface"] - 1.2)
    torque, err = t["torque"][inner], t["torque_error"][inner]
    assert inner.sum() >= 3 and np.all(err > 0)
    w = 1 / err ** 2
    mean = np.sum(w * torque) / np.sum(w)
    assert np.all(np.abs(torque - mean) < 3 * err)
    s_wall, s_err = _block_mean(series["wall_shear_stress"])
    area = 2 * math.pi * sc["inner_surface"] ** 2 * case.width
    assert abs(mean - area * s_wall) < 3 * math.hypot(area * s_err, 1 / math.sqrt(np.sum(w)))
    assert mean > 0


def test_outer_cylinder_carries_the_pressure(annulus3d):
    """The outer cylinder's radial contact force over its area 2 pi r_s W is the asked pressure (1) within 3
    block errors + 1e-3; radial momentum balance d(r Pi_rr)/dr = Pi_tt + rho u_theta^2 integrated from mid-gap
    to the cylinder gives its force per area back, b * 1 = r_m Pi_rr(r_m) + int (Pi_tt + rho u^2) dr, within
    10 %; no radial or axial mean flow; the shells hold the mass."""
    from ngflow.io.tables import read_table

    case, base, summary, series = annulus3d
    sn, sn_err = _block_mean(series["wall_normal_stress"])
    assert abs(sn - 1.0) < 3 * sn_err + 1e-3
    t = read_table(str(base / "out" / "profiles.csv"))
    sc = summary["scalars"]
    r, width = t["r"], sc["bin_width"]
    m = int(np.argmin(np.abs(r - 0.5 * (sc["inner_surface"] + sc["outer_surface"]))))
    qq = t["normal_stress_tt"] + t["density"] * t["velocity"] ** 2
    rhs = r[m] * t["normal_stress_rr"][m] + 0.5 * width * qq[m] + width * qq[m + 1:].sum()
    assert rhs == pytest.approx(sc["outer_surface"] * sn, rel=0.10)
    assert np.abs(t["radial_velocity"]).max() < 0.03 and np.abs(t["axial_velocity"]).max() < 0.05
    assert sc["mass_binned"] == pytest.approx(sc["mass_total"], rel=0.02)
    assert abs(summary["scalars"]["outer_surface"] - 2 * case.radius) < 1.0


def test_dataset_round_trip_through_the_fit_reader(annulus3d, tmp_path):
    """profile.toml reads with ngflow fit's reader (read_dataset) as the model's annular case at the measured
    inner surface radius, its rows those of profiles.csv with r <= 2R (r, v_theta, its error, mu, P, phi), the
    boundary velocity V less the measured slip, provenance dimension 3; written again with the stress of
    shells 1 d from the walls kept (this gap is 4 d), ngflow.fit with a 3D material fits A on it."""
    import ngflow
    from ngflow.dem.pipeline import coarse_grain_case
    from ngflow.io.spec import read_dataset
    from ngflow.io.tables import read_table

    case, base, summary, _ = annulus3d
    ds = read_dataset(str(base / "out" / "profile.toml"))
    sc = summary["scalars"]
    assert ds.geometry == "annular" and ds.parameters["radius"] == pytest.approx(sc["inner_surface"])
    assert ds.provenance["inputs"]["dimension"] == 3 and ds.provenance["inputs"]["width"] == case.width
    assert ds.boundary_velocity == pytest.approx(sc["inner_wall_velocity"] - sc["inner_wall_slip"])
    table = read_table(str(base / "out" / "profiles.csv"))
    kept = (table["r"] <= 2 * sc["inner_surface"]) & (table["velocity_error"] > 0)
    assert np.array_equal(ds.x, table["r"][kept]) and ds.x.size >= 6
    assert ds.velocity == pytest.approx(table["velocity"][kept], rel=1e-12)
    assert ds.packing_fraction == pytest.approx(table["packing_fraction"][kept], rel=1e-12)
    assert ds.mu == pytest.approx(table["mu"][kept], rel=1e-12)
    dumps = sorted(str(base / "run" / p) for p in os.listdir(base / "run") if p.startswith("dump-"))
    write_annular_datasets(coarse_grain_case(case, dumps), case, tmp_path, {"source": "test"}, exclude_walls=1.0)
    material = ngflow.Material(mu_s=0.38, b=0.94, A=0.5, alpha=0.5, dimension=3)
    result = ngflow.fit(read_dataset(str(tmp_path / "profile.toml")), parameters=("A",), material=material,
                        progress=False)
    assert result.material.dimension == 3 and np.isfinite(result.material.A) and result.material.A > 0


def test_stored_example_case_loads():
    """examples/dem/paper3d: the 3D annulus R = 10 d, W = 4 d, V = 1 with the paper's grains (mu_c = 0.4,
    e = 0.1, k_t = 0.5 k_n), the count that fills the gap at phi = 0.60, and an outer wall whose starting hole
    is smaller than the smallest flowing sphere."""
    case = load_case(os.path.join(ROOT, "examples", "dem", "paper3d", "annular3d_R10_W4_V1.toml"))
    assert (case.geometry, case.dimension, case.radius, case.width, case.wall_speed) == ("annular", 3, 10.0, 4.0,
                                                                                         1.0)
    assert (case.friction, case.restitution, case.tangential_ratio) == (0.4, 0.1, 0.5)
    assert case.grains == annulus_grain_count(10.0, 0.6, width=4.0)
    pk = initial_packing(case)
    outer = pk.kind == FIXED_WALL
    layers = np.unique(np.round(pk.position[outer, 2], 9)).size
    hole = wall_hole_diameter(np.hypot(*pk.position[outer][0, :2]), outer.sum() // layers, 4.0 / layers,
                              pk.diameter[outer].min())
    assert hole < 0.8


def test_stored_run_reads_and_balances():
    """examples/dem/paper3d/annular3d-R10-W4-V1 (regenerate: ngflow dem run annular3d_R10_W4_V1.toml; 36 min):
    its profile reads as the model's annular case at R = 10 (rows r <= 2R, provenance dimension 3, flagged not
    steady); in its profiles the outer wall sits within 0.1 d of 2R and the torque 2 pi r^2 W Pi_rt of the
    shells more than 1.5 d from the walls is within 5 % of the inner wall's 2 pi R^2 W S from its series
    (3.7 % measured); v_theta falls by more than two decades across the gap."""
    from ngflow.io.spec import read_dataset
    from ngflow.io.tables import read_table

    folder = os.path.join(ROOT, "examples", "dem", "paper3d", "annular3d-R10-W4-V1")
    ds = read_dataset(os.path.join(folder, "profile.toml"))
    assert ds.geometry == "annular" and ds.parameters["radius"] == pytest.approx(10.0, abs=1e-9)
    assert np.all(ds.x <= 20.0) and ds.provenance["inputs"]["dimension"] == 3 and ds.provenance["steady"] is False
    import json

    with open(os.path.join(folder, "summary.json"), encoding="utf-8") as fh:
        summary = json.load(fh)
    sc = summary["scalars"]
    assert abs(sc["outer_surface"] - 20.0) < 0.1
    t = read_table(os.path.join(folder, "profiles.csv"))
    series = read_table(os.path.join(folder, "series.csv"))
    s_wall = series["wall_shear_stress"][series["time"] > summary["average"][0]].mean()
    inner = (t["r"] > sc["inner_surface"] + 1.5) & (t["r"] < sc["outer_surface"] - 1.5)
    wall = 2 * math.pi * sc["inner_surface"] ** 2 * sc["width"] * s_wall
    assert t["torque"][inner].mean() == pytest.approx(wall, rel=0.05)
    assert t["velocity"][0] / t["velocity"][-1] > 100

