"""What the package writes, it reads back: datasets (CSV + TOML sidecar with provenance), CSV tables, TOML
tables; and a fit's problem survives pickling (to be evaluated in another process)."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

import ngflow
from ngflow.errors import InputError
from ngflow.io.datasets import MuIDataset, ProfileDataset
from ngflow.io.spec import dataset_from_spec, read_dataset, write_dataset
from ngflow.io.tables import read_table, write_csv
from ngflow.io.toml import dump_toml, tomllib

RNG = np.random.default_rng(7)


def _same(a, b):
    """Equal arrays, bit for bit (NaN where NaN)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape
    assert np.array_equal(a, b, equal_nan=True), (a, b)


def _profile(**kw):
    x = np.sort(RNG.uniform(25.2, 49.8, 30))
    mu = 0.6 * (25.0 / x) ** 2
    base = dict(name="ann", geometry="annular", parameters={"radius": 25.0, "wall_speed": 2.5}, x=x,
                velocity=np.exp(-(x - 25.0) / 3.0) * (1 + 0.01 * RNG.standard_normal(x.size)),
                velocity_unit="wall", sigma=RNG.uniform(0.01, 0.05, x.size),
                point_weight=RNG.uniform(0.5, 2.0, x.size), included=x < 45.0,
                exclusion=tuple("" if v < 45.0 else "outside exclude.range" for v in x), boundary_velocity=0.8,
                stress_source="measured", mu=mu, pressure=1.0 + 0.01 * RNG.standard_normal(x.size),
                stress_mask=x > 27.0, fit_weight=2.0, bc=("zero_flux", 0.25),
                provenance={"source": "synthetic DEM-like profile", "seed": 7, "bins": {"width_d": 0.8}})
    base.update(kw)
    return ProfileDataset(**base)


def test_profile_dataset_round_trip(tmp_path):
    ds = _profile()
    csv_path, toml_path = write_dataset(ds, tmp_path / "ann.toml", provenance={"writer": "test"})
    assert csv_path.endswith("ann.csv") and toml_path.endswith("ann.toml")
    back = read_dataset(toml_path)
    assert isinstance(back, ProfileDataset)
    for name in ("x", "velocity", "sigma", "point_weight", "mu", "pressure"):
        _same(getattr(back, name)[ds.stress_mask], getattr(ds, name)[ds.stress_mask])
    _same(back.x, ds.x)
    _same(back.velocity, ds.velocity)
    _same(back.sigma, ds.sigma)
    assert np.array_equal(back.included, ds.included)
    assert all(r == "included = 0 in the table" for r, keep in zip(back.exclusion, ds.included) if not keep)
    assert np.array_equal(back.stress_mask, ds.stress_mask)   # bins left out: empty mu / pressure cells
    assert (back.name, back.geometry, back.parameters) == (ds.name, ds.geometry, ds.parameters)
    assert (back.velocity_unit, back.boundary_velocity, back.stress_source) == ("wall", 0.8, "measured")
    assert back.fit_weight == 2.0 and tuple(back.bc) == ("zero_flux", 0.25)
    assert back.provenance == {"source": "synthetic DEM-like profile", "seed": 7, "bins": {"width_d": 0.8},
                               "writer": "test"}
    # the provenance heads the CSV too, for whoever opens only the table
    head = open(csv_path).read().splitlines()[:4]
    assert head[0].startswith("# ann: described by ann.toml") and "# source: synthetic DEM-like profile" in head
    # the model sees the same flow: same case, same measured field
    mat = ngflow.get_material("kk2012-disks")
    a, b = ds.case(mat), back.case(mat)
    probe = np.linspace(25.0, 50.0, 11)
    _same(a.friction_shape(probe), b.friction_shape(probe))
    assert (a.bc_a, a.bc_b, a.wall_speed) == (b.bc_a, b.bc_b, b.wall_speed)


def test_chute_and_stress_field_round_trip(tmp_path):
    x = np.linspace(-19.0, 19.0, 9)
    chute = ProfileDataset(name="c", geometry="chute", parameters={"width": 40.0, "weight": 0.02}, x=x,
                           velocity=1.0 - (x / 20.0) ** 2 + 0.01, velocity_unit="centre")
    back = read_dataset(write_dataset(chute, tmp_path / "c.csv")[1])
    _same(back.x, x)
    assert back.parameters == chute.parameters and back.velocity_unit == "centre" and back.provenance == {}
    xs = np.linspace(1.0, 9.0, 8)
    field = ProfileDataset(name="s", geometry="stress-field", x=xs, velocity=np.exp(-xs),
                           parameters={"a": 0.0, "b": 10.0, "metric": "cartesian", "fixed_end": "a"},
                           stress_source="measured", mu=0.3 + 0.02 * xs, bc=("local", "zero_flux"))
    assert field.geometry == "stress_field"       # either spelling names the registered class
    back = read_dataset(write_dataset(field, tmp_path / "s")[1])
    assert back.geometry == "stress_field" and back.parameters == field.parameters
    assert tuple(back.bc) == ("local", "zero_flux")   # (at a, at b), through walls.driven/fixed and fixed_end
    _same(back.mu, field.mu)


def test_provenance_dates_become_text_for_the_json_report(tmp_path):
    (tmp_path / "p.csv").write_text("x,v\n26,1\n30,0.1\n")
    (tmp_path / "p.toml").write_text('file = "p.csv"\n[geometry]\ntype = "annular"\nradius = 25\n'
                                     'wall_speed = 1\n[provenance]\ndate = 2024-05-01\n'
                                     'runs = [{ id = 1, at = 2024-05-01T10:00:00 }]\n')
    ds = read_dataset(tmp_path / "p.toml")
    assert ds.provenance == {"date": "2024-05-01", "runs": [{"id": 1, "at": "2024-05-01T10:00:00"}]}
    import json

    assert json.loads(json.dumps(ds.to_dict()))["provenance"]["date"] == "2024-05-01"


def test_mu_i_dataset_round_trip(tmp_path):
    i = np.linspace(0.01, 0.3, 12)
    ds = MuIDataset("mui", i, 0.26 + 1.05 * i, sigma=np.full(i.size, 0.005), included=i < 0.25,
                    exclusion=tuple("" if v < 0.25 else "x" for v in i), provenance={"run": "homogeneous"})
    back = read_dataset(write_dataset(ds, tmp_path / "mui.toml")[1])
    assert isinstance(back, MuIDataset)
    _same(back.inertial_number, i)
    _same(back.mu, ds.mu)
    _same(back.sigma, ds.sigma)
    assert np.array_equal(back.included, ds.included) and back.provenance == {"run": "homogeneous"}


def test_dimensional_dataset_is_written_in_model_units_with_its_conversion(tmp_path):
    f = tmp_path / "dim.csv"
    f.write_text("z,u\n10,0.01\n40,0.1\n70,0.3\n")
    ds = dataset_from_spec({"file": str(f), "geometry": {"type": "planar", "height": "8 cm", "wall_speed": "0.4 m/s"},
                            "columns": {"position": "z", "velocity": "u"},
                            "position": {"unit": "mm", "origin": "fixed_wall"}, "velocity": {"unit": "m/s"},
                            "units": {"grain_diameter": "2 mm", "wall_pressure": "1600 Pa", "density": 2500,
                                      "gravity": 9.81, "packing_fraction": 0.6}}, dimension=3)
    back = read_dataset(write_dataset(ds, tmp_path / "model.toml")[1])
    _same(back.x, ds.x)
    _same(back.velocity, ds.velocity)
    assert back.conversion is None and back.parameters == ds.parameters
    assert back.provenance["converted"] == ds.conversion.steps


def test_columns_with_a_description(tmp_path):
    cols = {"r": np.array([26.0, 30.0, 40.0]), "v": np.array([1.0, 0.2, 1e-3])}
    desc = {"name": "given", "geometry": {"type": "annular", "radius": 25, "wall_speed": 2.5},
            "columns": {"position": "r", "velocity": "v"}}
    back = read_dataset(write_dataset(cols, tmp_path / "given", provenance={"by": "hand"}, description=desc)[1])
    _same(back.x, cols["r"])
    assert back.name == "given" and back.provenance == {"by": "hand"}
    with pytest.raises(InputError, match="columns need a description"):
        write_dataset(cols, tmp_path / "x")
    with pytest.raises(InputError, match="provenance.when = None cannot be written to TOML"):
        write_dataset(cols, tmp_path / "y", description=desc, provenance={"when": None})
    assert not (tmp_path / "y.csv").exists()          # nothing written when the sidecar cannot be
    with pytest.raises(InputError, match="data must be a ProfileDataset, a MuIDataset or a dict of columns"):
        write_dataset([1, 2], tmp_path / "z")


def test_write_csv_reads_back_bit_for_bit(tmp_path):
    a = RNG.standard_normal(20) * 10.0 ** RNG.integers(-300, 300, 20)
    b = np.array([1.0, math.nan, -0.0, 2.5])
    text = write_csv(tmp_path / "t.csv", {"a": a, "b": b}, ["made by a test", "# already a comment"])
    assert text.splitlines()[:3] == ["# made by a test", "# already a comment", "a,b"]
    assert open(tmp_path / "t.csv").read() == text
    back = read_table(tmp_path / "t.csv")
    _same(back["a"], a)
    _same(back["b"], np.concatenate([b, np.full(16, np.nan)]))   # shorter column: padded with empty cells
    assert write_csv(None, {"x": [1 / 3]}, digits=4).splitlines()[-1] == "0.3333"
    with pytest.raises(InputError, match="CSV column names must be"):
        write_csv(None, {"a,b": [1.0]})


def test_dump_toml_reads_back():
    data = {"name": 'a "quoted" name\twith tab', "n": 3, "x": 0.1, "flag": False, "list": [1, 2.5, "s"],
            "geometry": {"type": "annular", "radius": 25.0}, "provenance": {"note": "é ünïcode", "sub": {"k": 1}},
            "key with space": 1}
    assert tomllib.loads(dump_toml(data)) == data
    with pytest.raises(InputError, match=r"x = nan cannot be written to TOML"):
        dump_toml({"x": math.nan})


def test_a_fit_problem_pickles_and_evaluates_the_same():
    from ngflow.analysis.calibration.problem import Evaluations, Problem

    x = np.linspace(25.5, 45.0, 12)
    ds = ProfileDataset(name="a", geometry="annular", parameters={"radius": 25.0, "wall_speed": 0.25}, x=x,
                        velocity=np.exp(-(x - 25.0) / 4.0), velocity_unit="wall")
    problem = Problem((ds,), ngflow.get_material("kk2012-disks"), ("A", "alpha"), (),
                      ngflow.FitOptions(points=200, progress=False))
    theta = np.log([0.4, 0.5])
    here = Evaluations(problem)
    r0, _ = here(theta)
    copy = pickle.loads(pickle.dumps(problem))
    r1, _ = Evaluations(copy)(theta)
    _same(r0, r1)
    assert here.count == 1 and set(here.meshes) == {0}    # the state of the fit is the caller's
    assert not hasattr(problem, "__dict__") or "meshes" not in vars(problem)
