"""The dataset format: unit conversion against hand-computed numbers, coordinate maps, exclusions, and every
malformed input giving an InputError that names the field."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from ngflow.io.datasets import Conversion, MuIDataset, ProfileDataset, parse_quantity, read_table
from ngflow.io.spec import dataset_from_spec, read_dataset
from ngflow.errors import InputError

DATA = os.path.join(os.path.dirname(__file__), "data")
GUILLARD = os.path.join(DATA, "guillard2016-planar-shear-gravity-dem.csv")


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def _profile_csv(tmp_path, x, v, extra=None, name="p.csv"):
    cols = {"x": x, "v": v, **(extra or {})}
    lines = ["# a comment line, as provenance", ",".join(cols)]
    for row in zip(*cols.values()):
        lines.append(",".join(repr(float(c)) for c in row))
    return _write(tmp_path, name, "\n".join(lines) + "\n")


# -- units -------------------------------------------------------------------------------------------------
def test_parse_quantity_units_and_errors():
    assert parse_quantity("2 mm", "length", "d") == pytest.approx(2e-3)
    assert parse_quantity("2.5 g/cm^3", "density", "rho") == pytest.approx(2500.0)
    assert parse_quantity(0.4, "velocity", "U") == pytest.approx(0.4)
    with pytest.raises(InputError, match=r"U must be a number \(SI\) or .<number> <unit>."):
        parse_quantity("0.4", "velocity", "U")
    assert parse_quantity(1600, "pressure", "P") == 1600.0
    with pytest.raises(InputError, match=r"units.grain_diameter: unknown length unit 'furlong'"):
        parse_quantity("1 furlong", "length", "units.grain_diameter")
    with pytest.raises(InputError, match=r"units.wall_pressure must be"):
        parse_quantity("-3 Pa", "pressure", "units.wall_pressure")


def test_conversion_3d_hand_computed():
    """d = 2 mm, P = 1600 Pa, rho_s = 2500 kg/m^3: sqrt(P/rho) = 0.8 m/s; w = 0.6*2500*9.81*0.002/1600."""
    conv = Conversion.from_spec({"grain_diameter": "2 mm", "wall_pressure": "1.6 kPa", "density": "2500 kg/m^3",
                                 "gravity": 9.81, "packing_fraction": 0.6}, 3)
    assert conv.velocity_scale == pytest.approx(0.8, rel=1e-14)
    assert conv.time_scale == pytest.approx(0.002 / 0.8, rel=1e-14)
    assert conv.weight == pytest.approx(0.6 * 2500 * 9.81 * 0.002 / 1600, rel=1e-14)
    assert conv.length("0.08 m", "geometry.height") == pytest.approx(40.0)
    assert conv.speed("40 cm/s", "geometry.wall_speed") == pytest.approx(0.5)
    assert any("40 d" in s for s in conv.steps) and any("0.5 (model" in s for s in conv.steps)


def test_conversion_2d_hand_computed():
    """d = 1 mm, P = 10 N/m, m = 1e-4 kg: d sqrt(P/m) = 0.316227766 m/s; w = 4 m g phi / (P pi d) = 0.0999238."""
    conv = Conversion.from_spec({"grain_diameter": "1 mm", "wall_pressure": "10 N/m", "grain_mass": "0.1 g",
                                 "gravity": "9.81 m/s^2", "packing_fraction": 0.8}, 2)
    assert conv.velocity_scale == pytest.approx(0.316227766016838, rel=1e-12)
    assert conv.time_scale == pytest.approx(math.sqrt(1e-4 / 10), rel=1e-14)
    assert conv.weight == pytest.approx(0.0999238, rel=1e-6)


def test_conversion_errors_name_the_field():
    with pytest.raises(InputError, match="units.density"):
        Conversion.from_spec({"grain_diameter": "1 mm", "wall_pressure": "10 Pa"}, 3)
    with pytest.raises(InputError, match="units.grain_mass is for 2D"):
        Conversion.from_spec({"grain_diameter": "1 mm", "wall_pressure": "10 Pa", "density": 1000,
                              "grain_mass": 1}, 3)
    with pytest.raises(InputError, match="packing_fraction or units.bulk_density"):
        Conversion.from_spec({"grain_diameter": "1 mm", "wall_pressure": "10 Pa", "density": 1000,
                              "gravity": 9.81}, 3)
    with pytest.raises(InputError, match="units: unknown key"):
        Conversion.from_spec({"grain_diameter": "1 mm", "wall_pressure": "10 Pa", "density": 1000,
                              "colour": 1}, 3)


def test_dimensional_profile_converted(tmp_path):
    """Positions in mm from the fixed bottom wall, speeds in m/s: depth in d and speeds in sqrt(P/rho_s)."""
    z_mm = np.array([10.0, 40.0, 70.0])
    v_ms = np.array([0.01, 0.1, 0.3])
    f = _profile_csv(tmp_path, z_mm, v_ms)
    ds = dataset_from_spec({"file": f, "geometry": {"type": "planar", "height": "8 cm", "wall_speed": "0.4 m/s"},
                            "position": {"unit": "mm", "origin": "fixed_wall"}, "velocity": {"unit": "m/s"},
                            "units": {"grain_diameter": "2 mm", "wall_pressure": "1600 Pa",
                                      "density": "2500 kg/m^3", "gravity": 9.81, "packing_fraction": 0.6}},
                           dimension=3)
    np.testing.assert_allclose(ds.x, 40.0 - z_mm / 2.0)
    np.testing.assert_allclose(ds.velocity, v_ms / 0.8)
    assert ds.parameters["height"] == pytest.approx(40.0)
    assert ds.parameters["wall_speed"] == pytest.approx(0.5)
    assert ds.parameters["weight"] == pytest.approx(0.6 * 2500 * 9.81 * 0.002 / 1600)
    assert ds.to_dict()["conversion"]["velocity_scale"] == pytest.approx(0.8)


# -- coordinates, exclusions, weights ----------------------------------------------------------------------
def test_position_origins(tmp_path):
    f = _profile_csv(tmp_path, np.array([0.1, 0.5, 0.9]), np.array([1.0, 0.5, 0.1]))
    ann = dataset_from_spec({"file": f, "geometry": {"type": "annular", "radius": 20, "wall_speed": 2.0},
                             "position": {"unit": "R", "origin": "inner_wall"}})
    np.testing.assert_allclose(ann.x, 20.0 + 20.0 * np.array([0.1, 0.5, 0.9]))
    pl = dataset_from_spec({"file": f, "geometry": {"type": "planar", "height": 30, "weight_ratio": 0.35,
                                                    "wall_speed": 1.0},
                            "position": {"unit": "H", "origin": "fixed_wall"}})
    np.testing.assert_allclose(pl.x, 30.0 * (1 - np.array([0.1, 0.5, 0.9])))
    assert pl.parameters["weight"] == pytest.approx(0.35 / 30)
    ch = dataset_from_spec({"file": f, "geometry": {"type": "chute", "width": 40, "weight": 0.02},
                            "position": {"unit": "W", "origin": "wall"}})
    np.testing.assert_allclose(ch.x, 40 * np.array([0.1, 0.5, 0.9]) - 20)
    with pytest.raises(InputError, match=r"position.unit = 'R' does not apply to planar"):
        dataset_from_spec({"file": f, "geometry": {"type": "planar", "height": 30, "wall_speed": 1.0},
                           "position": {"unit": "R"}})


def test_exclusion_rules_and_reasons(tmp_path):
    x = np.array([0.2, 1.5, 5.0, 10.0, 18.0, 19.5, 12.0])
    v = np.array([2.4, 2.0, 1.0, 0.1, 1e-4, 1e-5, -1e-6])
    f = _profile_csv(tmp_path, x, v, {"w": np.arange(1.0, 8.0)})
    ds = dataset_from_spec({"file": f, "geometry": {"type": "planar", "height": 20, "wall_speed": 2.5},
                            "columns": {"weight": "w"},
                            "exclude": {"driven_wall": 1.0, "fixed_wall": 1.0, "min_velocity": 5e-5}})
    assert list(ds.included) == [False, True, True, True, True, False, False]
    assert ds.exclusion[0] == "near the driving wall"
    assert ds.exclusion[5] == "near the fixed wall"
    assert ds.exclusion[6] == "velocity <= 0 (no logarithm)"
    np.testing.assert_allclose(ds.point_weight, np.arange(1.0, 8.0))
    ds2 = dataset_from_spec({"file": f, "geometry": {"type": "planar", "height": 20, "wall_speed": 2.5},
                             "exclude": {"min_velocity": 5e-4, "range": [1.0, 15.0]}})
    assert list(ds2.included) == [False, True, True, True, False, False, False]
    assert ds2.exclusion[4] == "below exclude.min_velocity" and ds2.exclusion[0] == "outside exclude.range"
    assert ds2.to_dict()["excluded"]["outside exclude.range"] == 1


def test_uncertainty_columns(tmp_path):
    f = _profile_csv(tmp_path, np.array([1.0, 2.0]), np.array([2.0, 0.5]), {"dv": np.array([0.2, 0.01])})
    ds = dataset_from_spec({"file": f, "geometry": {"type": "planar", "height": 5, "wall_speed": 2.5},
                            "columns": {"velocity_error": "dv"}})
    np.testing.assert_allclose(ds.sigma, [0.1, 0.02])
    ds = dataset_from_spec({"file": f, "geometry": {"type": "planar", "height": 5, "wall_speed": 2.5},
                            "velocity": {"relative_error": 0.03}})
    np.testing.assert_allclose(ds.sigma, [0.03, 0.03])


def test_sidecar_found_from_csv_and_overrides(tmp_path):
    f = _profile_csv(tmp_path, np.array([26.0, 30.0]), np.array([1.0, 0.1]), name="ann.csv")
    _write(tmp_path, "ann.toml", 'file = "ann.csv"\nname = "ann"\n[geometry]\ntype = "annular"\nradius = 25\n'
                                 'wall_speed = 2.5\n')
    ds = read_dataset(f)
    assert isinstance(ds, ProfileDataset) and ds.name == "ann" and ds.interval() == (25.0, 50.0)
    ds = read_dataset(str(tmp_path / "ann.toml"), overrides={"fit_weight": 3.0, "velocity": {"unit": "wall"}})
    assert ds.fit_weight == 3.0 and ds.velocity_unit == "wall"


def test_mu_i_dataset(tmp_path):
    f = _write(tmp_path, "mui.csv", "I,mu,err\n0.01,0.27,0.01\n0.1,0.36,0.01\n0.3,0.58,0.02\n")
    ds = dataset_from_spec({"kind": "mu_I", "file": f, "columns": {"mu_error": "err"},
                            "exclude": {"range": [0.0, 0.2]}})
    assert isinstance(ds, MuIDataset)
    np.testing.assert_allclose(ds.inertial_number, [0.01, 0.1, 0.3])
    assert list(ds.included) == [True, True, False]
    np.testing.assert_allclose(ds.sigma, [0.01, 0.01, 0.02])
    with pytest.raises(InputError, match=r"\[geometry\] does not apply to kind = 'mu_I'"):
        dataset_from_spec({"kind": "mu_I", "file": f, "geometry": {"type": "planar"}})


def test_measured_pressure_is_continued_to_the_walls_but_stays_positive(tmp_path):
    """A DEM shear's noisy end bins (0.91 then 1.31, 1 d apart) continued linearly reach -0.11 at the wall;
    the continuation stops at half the smallest measured pressure, so the dataset can still be solved."""
    x = np.arange(0.5, 20.0, 1.0)
    p = np.ones_like(x)
    p[2], p[3] = 0.91, 1.31          # the first two bins kept (exclude_walls = 2 drops x = 0.5, 1.5)
    f = _profile_csv(tmp_path, x, np.linspace(0.1, 1.0, x.size), {"mu": np.full_like(x, 0.4), "P": p})
    ds = dataset_from_spec({"file": f, "geometry": {"type": "planar", "height": 20.0, "wall_speed": 1.0},
                            "columns": {"mu": "mu", "pressure": "P"}, "stress": {"source": "measured",
                                                                                 "exclude_walls": 2.0}})
    _, p_f = ds.stress_interpolants()
    assert p_f(np.array([2.5, 3.5])) == pytest.approx([0.91, 1.31], rel=1e-12)
    assert p_f(np.array([2.0]))[0] == pytest.approx(0.91 - 0.5 * 0.4, rel=1e-12)   # still the line here
    assert p_f(np.array([0.0]))[0] == pytest.approx(0.5 * 0.91, rel=1e-12)         # not -0.11
    res = __import__("ngflow").solve(ds.case(__import__("ngflow").get_material("kk2012-disks")))
    assert res.success, res.message


def test_measured_stress_interpolant_reproduces_samples(tmp_path):
    x = np.linspace(26.0, 49.0, 12)
    mu = 0.6 * (25.0 / x) ** 2
    f = _profile_csv(tmp_path, x, np.exp(-(x - 25.0) / 3), {"mu": mu, "P": np.ones_like(x)})
    ds = dataset_from_spec({"file": f, "geometry": {"type": "annular", "radius": 25, "wall_speed": 2.5},
                            "columns": {"mu": "mu", "pressure": "P"}, "stress": {"source": "measured",
                                                                                 "exclude_walls": 2.0}})
    mu_f, p_f = ds.stress_interpolants()
    np.testing.assert_allclose(mu_f(x[1:-1]), mu[1:-1], rtol=1e-12)
    # continued linearly from the retained bins out to the walls (finite, close to the ideal field)
    assert mu_f(np.array([25.0]))[0] == pytest.approx(0.6, rel=0.08)
    assert np.all(p_f(np.array([25.0, 50.0])) == 1.0)
    case = ds.case(__import__("ngflow").get_material("kk2012-disks"))
    assert case.drive().kind == "speed" and case.friction_shape(np.array([25.0]))[0] == pytest.approx(1.0)


# -- shipped real data -------------------------------------------------------------------------------------
def test_guillard_copy_keeps_provenance_and_maps_to_depth():
    with open(GUILLARD) as fh:
        head = fh.readline()
    assert "Guillard, Forterre & Pouliquen" in head
    table = read_table(GUILLARD)
    assert set(table) == {"u_over_U", "z_over_H"} and table["z_over_H"].size == 21
    ds = dataset_from_spec({"file": GUILLARD, "geometry": {"type": "planar", "height": 40, "weight_ratio": 0.35,
                                                           "wall_speed": 2.0},
                            "columns": {"position": "z_over_H", "velocity": "u_over_U"},
                            "position": {"unit": "H", "origin": "fixed_wall"}, "velocity": {"unit": "wall"}})
    np.testing.assert_allclose(ds.x, 40 * (1 - table["z_over_H"]))
    assert np.all((ds.x > 0) & (ds.x < 40)) and np.all(ds.included)


# -- malformed input ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("text, match", [
    ("x,v\n1,2\n3,abc\n", r"data row 2, column 'v': not a number: 'abc'"),
    ("x,v\n1,2\n3\n", r"data row 2 has 1 fields, the header has 2"),
    ("# only a comment\n", r"no header row"),
    ("x,x\n1,2\n", r"header row must name every column once"),
    ("x,v\n", r"no data rows"),
    ("x,v\n1,\n", r"column 'v' \(velocity\) has a missing"),
])
def test_malformed_tables(tmp_path, text, match):
    f = _write(tmp_path, "bad.csv", text)
    with pytest.raises(InputError, match=match):
        dataset_from_spec({"file": f, "geometry": {"type": "planar", "height": 10, "wall_speed": 1.0}})


@pytest.mark.parametrize("spec, match", [
    ({"geometry": {"type": "ring"}}, r"geometry.type must be one of"),
    ({"geometry": {"type": "annular", "wall_speed": 1}}, r"geometry.radius is required for annular"),
    ({"geometry": {"type": "annular", "radius": 25}}, r"geometry.wall_speed is required for annular"),
    ({"geometry": {"type": "annular", "radius": -2, "wall_speed": 1}}, r"geometry.radius must be > 0"),
    ({"geometry": {"type": "annular", "radius": 25, "wall_speed": 1, "height": 3}},
     r"geometry \(annular\): unknown key\(s\) height"),
    ({"geometry": {"type": "annular", "radius": "25 mm", "wall_speed": 1}}, r"has a unit but the dataset has no"),
    ({"geometry": {"type": "chute", "width": 40}}, r"geometry.weight .* is required for the chute"),
    ({"geometry": {"type": "chute", "width": 80, "weight": 0.02}, "velocity": {"boundary_velocity": "fit"}},
     r"boundary_velocity applies to wall-driven flows"),
    ({"geometry": {"type": "chute", "width": 80, "weight": 0.02}, "velocity": {"unit": "wall"}},
     r"velocity.unit = 'wall' needs a wall-driven geometry"),
    ({"geometry": {"type": "annular", "radius": 5, "wall_speed": 1}},
     r"position 26 \(row 1\) lies outside .* position.unit"),
    ({"geometry": {"type": "annular", "radius": 25, "wall_speed": 1}, "colour": "red"},
     r"dataset: unknown key\(s\) colour"),
    ({"geometry": {"type": "annular", "radius": 25, "wall_speed": 1}, "columns": {"velocity": "speed"}},
     r"columns.velocity names column 'speed', not in the file"),
    ({"geometry": {"type": "annular", "radius": 25, "wall_speed": 1}, "velocity": {"unit": "furlong/s"}},
     r"velocity.unit must be"),
    ({"geometry": {"type": "annular", "radius": 25, "wall_speed": 1}, "exclude": {"walls": -1}},
     r"exclude.walls must be >= 0"),
    ({"geometry": {"type": "annular", "radius": 25, "wall_speed": 1}, "stress": {"source": "measured"}},
     r"stress.source = 'measured' needs columns.mu"),
    ({"geometry": {"type": "annular", "radius": 25, "wall_speed": 1}, "fit_weight": 0},
     r"fit_weight must be > 0"),
    ({"geometry": {"type": "annular", "radius": 25, "wall_speed": 1}, "units": {"grain_diameter": "1 mm"}},
     r"needs the dimension"),
])
def test_bad_specs_name_the_field(tmp_path, spec, match):
    f = _profile_csv(tmp_path, np.array([26.0, 30.0]), np.array([1.0, 0.1]))
    with pytest.raises(InputError, match=match):
        dataset_from_spec({"file": f, **spec})


def test_missing_files_and_bad_toml(tmp_path):
    with pytest.raises(InputError, match="data file not found"):
        dataset_from_spec({"file": str(tmp_path / "nope.csv"), "geometry": {"type": "planar"}})
    with pytest.raises(InputError, match="dataset description not found"):
        read_dataset(str(tmp_path / "nope.toml"))
    bad = _write(tmp_path, "bad.toml", "file = \n")
    with pytest.raises(InputError, match="not valid TOML"):
        read_dataset(bad)


def test_measured_stress_positions_equal_to_rounding_are_one_sample():
    """A chute's bins at -x and x, folded to |x|, differ by rounding; kept apart they wreck the interpolant."""
    from ngflow.io.datasets import ProfileDataset

    x = np.linspace(1.0, 19.0, 10)
    xs = np.concatenate([-x[::-1] * (1 + 1e-15), x])
    mu = 0.02 * np.abs(xs)
    ds = ProfileDataset(name="c", geometry="chute", parameters={"width": 40.0, "weight": 0.02}, x=xs,
                        velocity=np.ones_like(xs), mu=mu, pressure=np.ones_like(xs), stress_source="measured")
    f_mu, f_p = ds.stress_interpolants()
    probe = np.linspace(1.0, 19.0, 37)
    np.testing.assert_allclose(f_mu(probe), 0.02 * probe, rtol=1e-12)
    np.testing.assert_allclose(f_p(probe), 1.0, rtol=1e-12)


def test_a_measured_stress_with_every_row_next_to_a_wall_is_refused_by_name(tmp_path):
    """All rows within stress.exclude_walls of a wall (a narrow DEM cell) leave no sample: an InputError
    naming the setting, not NumPy's error from an empty selection."""
    x = np.linspace(0.5, 3.5, 4)
    f = _profile_csv(tmp_path, x, np.linspace(0.1, 1.0, x.size), {"mu": np.full_like(x, 0.4), "P": np.ones_like(x)})
    ds = dataset_from_spec({"file": f, "geometry": {"type": "planar", "height": 4.0, "wall_speed": 1.0},
                            "columns": {"mu": "mu", "pressure": "P"}, "stress": {"source": "measured",
                                                                                 "exclude_walls": 2.0}})
    with pytest.raises(InputError, match=r"needs >= 4 distinct positions away from the walls "
                                         r"\(stress.exclude_walls\), got 0"):
        ds.stress_interpolants()
