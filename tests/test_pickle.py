"""Cluster-ready objects: every case, material, dataset and result pickles to an equal object, and a case
solved in a worker process (spawn start method, as on a cluster or under macOS/Windows) gives the same
result bit for bit as in this process.

"Equal" is checked field by field, recursively (arrays bit for bit, NaN equal to NaN, functions by identity:
a module-level function pickles by reference), since the datasets compare by identity and a case holding
sampled arrays cannot use ``==``; the unpickled cases are also solved, and must give the same numbers.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import math
import multiprocessing
import os
import pickle

import numpy as np
import pytest

import ngflow
from ngflow.analysis.calibration import fit, predict_profile
from ngflow.analysis.locus import locus_from_result
from ngflow.io.datasets import MuIDataset, ProfileDataset
from ngflow.io.spec import dataset_from_spec

DATA = os.path.join(os.path.dirname(__file__), "data")
GUILLARD = os.path.join(DATA, "guillard2016-planar-shear-gravity-dem.csv")


def wall_friction(x):
    """A module-level field function (pickled by reference): an annulus-like mu(r) on [10, 20]."""
    return 0.55 * (10.0 / x) ** 2


def assert_same(a, b, path="obj"):
    """Recursive equality: same types, arrays bit for bit (NaN == NaN), dataclass fields and instance
    dictionaries compared member by member, functions and classes by identity."""
    assert type(a) is type(b), f"{path}: {type(a).__name__} vs {type(b).__name__}"
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, path
        np.testing.assert_array_equal(a, b, err_msg=path)
    elif isinstance(a, (float, np.floating)):
        assert (math.isnan(a) and math.isnan(b)) or a == b, f"{path}: {a!r} vs {b!r}"
    elif isinstance(a, dict):
        assert list(a) == list(b), f"{path}: keys {list(a)} vs {list(b)}"
        for k in a:
            assert_same(a[k], b[k], f"{path}[{k!r}]")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{path}[{i}]")
    elif callable(a) and not hasattr(a, "__dict__") or isinstance(a, type) or hasattr(a, "__code__"):
        assert a is b, f"{path}: {a!r} is not {b!r}"
    elif hasattr(a, "__dict__") or dataclasses.is_dataclass(a):
        state_a = dict(vars(a)) if hasattr(a, "__dict__") else {}
        state_b = dict(vars(b)) if hasattr(b, "__dict__") else {}
        for f in dataclasses.fields(a) if dataclasses.is_dataclass(a) else ():
            state_a.setdefault(f.name, getattr(a, f.name))
            state_b.setdefault(f.name, getattr(b, f.name))
        assert_same(state_a, state_b, path)
    else:
        assert a == b, f"{path}: {a!r} vs {b!r}"


def round_trip(obj):
    """Pickle with the highest protocol and back; the copy must be a new object equal to the original."""
    copy = pickle.loads(pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL))
    assert copy is not obj
    assert_same(obj, copy)
    return copy


def assert_same_solution(a, b):
    for name in ngflow.results.PROFILE_FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.scalars == b.scalars and (a.success, a.status, a.niter, a.residual) == (b.success, b.status, b.niter,
                                                                                      b.residual)


# -- cases and materials -------------------------------------------------------------------------------------
R = np.linspace(10.0, 20.0, 12)
CASES = {
    "annular": ngflow.AnnularShear(radius=50, wall_speed=2.5),
    "annular-stress-zero-flux": ngflow.AnnularShear(radius=20, wall_stress=0.6, outer_wall="zero_flux"),
    "planar": ngflow.PlanarShear(height=40, weight=0.08, wall_speed=2.5, bottom_wall=0.0),
    "chute": ngflow.VerticalChute(width=40, weight=0.02, material="hk2013-glass-beads"),
    "stress-field-constant": ngflow.StressField(a=0.0, b=20.0, mu=0.3, pressure_field=1.5, bc_a="symmetry"),
    "stress-field-sampled": ngflow.StressField(a=10.0, b=20.0, mu=(R, wall_friction(R)), geometry_metric="polar",
                                               pressure_field=(R, 1.0 + 0.01 * R), fixed_end="b"),
    "stress-field-function": ngflow.StressField(a=10.0, b=20.0, mu=wall_friction, geometry_metric="polar",
                                                wall_speed=1.0),
}

if "incline" in ngflow.GEOMETRIES:      # the inclined layer (issue 10), once its module is registered
    CASES["incline"] = ngflow.GEOMETRIES["incline"](thickness=20.0, angle=30.0)


def test_every_registered_geometry_is_covered():
    """A geometry registered without a case here fails: add one to CASES (cluster runs pickle every case)."""
    assert set(ngflow.GEOMETRIES) <= {type(c).name for c in CASES.values()}


@pytest.mark.parametrize("name", list(CASES))
def test_case_pickles_to_an_equal_case_that_solves_identically(name):
    case = CASES[name]
    copy = round_trip(case)
    if name.startswith("stress-field"):
        probe = np.linspace(*case.interval(), 33)
        np.testing.assert_array_equal(copy.friction_shape(probe), case.friction_shape(probe))
        np.testing.assert_array_equal(copy.pressure(probe), case.pressure(probe))
    else:
        assert copy == case and hash(copy) == hash(case)
    assert copy.parameters() == case.parameters() and copy.material == case.material
    assert_same_solution(ngflow.solve(copy, points=400), ngflow.solve(case, points=400))


@pytest.mark.parametrize("name", list(ngflow.MATERIALS))
def test_material_preset_pickles_to_an_equal_material(name):
    material = ngflow.MATERIALS[name]
    copy = round_trip(material)
    assert copy == material and hash(copy) == hash(material) and copy.to_dict() == material.to_dict()


# -- datasets ------------------------------------------------------------------------------------------------
def _measured_annular(tmp_path):
    x = np.linspace(26.0, 49.0, 12)
    mu = 0.6 * (25.0 / x) ** 2
    path = tmp_path / "measured.csv"
    path.write_text("x,v,mu,P\n" + "\n".join(f"{a:.17g},{v:.17g},{m:.17g},1.0" for a, v, m in
                                              zip(x, np.exp(-(x - 25.0) / 3.0), mu)) + "\n")
    return dataset_from_spec({"file": str(path), "geometry": {"type": "annular", "radius": 25, "wall_speed": 2.5},
                              "columns": {"mu": "mu", "pressure": "P"},
                              "stress": {"source": "measured", "exclude_walls": 2.0}})


def test_profile_datasets_pickle_with_their_conversion_and_measured_stress(tmp_path):
    """The shipped Guillard profile in SI units (a Conversion attached), and a profile with measured stresses,
    whose case (a StressField through the interpolated samples) must pickle and solve identically too."""
    dimensional = dataset_from_spec(
        {"file": GUILLARD, "geometry": {"type": "planar", "height": "0.075 m", "wall_speed": "2.5 m/s"},
         "columns": {"position": "z_over_H", "velocity": "u_over_U"},
         "position": {"unit": "H", "origin": "fixed_wall"}, "velocity": {"unit": "wall", "boundary_velocity": "fit"},
         "exclude": {"min_velocity": 0.005},
         "units": {"grain_diameter": "0.9375 mm", "wall_pressure": "1600 Pa", "density": "1000 kg/m^3",
                   "bulk_density": "1000 kg/m^3", "gravity": "7.5 m/s^2"}}, dimension=3)
    assert isinstance(dimensional, ProfileDataset) and dimensional.conversion is not None
    assert not dimensional.included.all()
    copy = round_trip(dimensional)
    assert copy.to_dict() == dimensional.to_dict()
    measured = _measured_annular(tmp_path)
    assert measured.stress_source == "measured"
    copy = round_trip(measured)
    material = ngflow.get_material("kk2012-disks")
    case, case_copy = measured.case(material), round_trip(copy.case(material))
    assert_same_solution(ngflow.solve(case_copy, points=400), ngflow.solve(case, points=400))


def test_mu_i_dataset_pickles(tmp_path):
    path = tmp_path / "mui.csv"
    path.write_text("I,mu,err\n0.01,0.27,0.01\n0.1,0.36,0.01\n0.3,0.58,0.02\n")
    ds = dataset_from_spec({"kind": "mu_I", "file": str(path), "columns": {"mu_error": "err"},
                            "exclude": {"range": [0.0, 0.2]}})
    assert isinstance(ds, MuIDataset) and list(ds.included) == [True, True, False]
    assert round_trip(ds).to_dict() == ds.to_dict()


# -- results -------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def annular_result():
    return ngflow.solve(CASES["annular"])


def test_steady_and_failed_results_pickle(annular_result):
    copy = round_trip(annular_result)
    assert_same_solution(copy, annular_result)
    assert copy.to_dict() == annular_result.to_dict()
    failed = ngflow.solve(CASES["annular"], maxiter=1, points=400)
    assert not failed.success
    round_trip(failed)


def test_locus_result_pickles(annular_result):
    from ngflow._threads import single_threaded_blas

    with single_threaded_blas():
        loc = locus_from_result(annular_result)
    copy = round_trip(loc)
    np.testing.assert_array_equal(copy.fit(copy.x, 2), loc.fit(loc.x, 2))   # the spline still evaluates


def test_calibration_result_pickles_with_its_local_law_fit():
    truth = dataclasses.replace(ngflow.get_material("kk2012-disks"), A=0.4)
    x = np.linspace(50.5, 95.0, 30)
    ds = ProfileDataset(name="annular", geometry="annular", parameters={"radius": 50.0, "wall_speed": 2.5}, x=x,
                        velocity=np.ones_like(x))
    v, _, _ = predict_profile(ds, truth, points=400)
    ds = dataclasses.replace(ds, velocity=v * (1 + 0.02 * np.random.default_rng(0).standard_normal(x.size)),
                             sigma=None, point_weight=None, included=None, exclusion=())
    res = fit(ds, ["A"], "kk2012-disks", points=200, starts=1, progress=False)
    assert res.success and res.local is not None and abs(res.parameters["A"].value / 0.4 - 1) < 0.05
    copy = round_trip(res)
    assert copy.to_dict() == res.to_dict() and copy.summary() == res.summary()


# -- a worker process ----------------------------------------------------------------------------------------
def _pid(_):
    return os.getpid()


def test_cases_solved_in_spawned_workers_match_in_process_bit_for_bit():
    """Two workers started by ``spawn`` (a fresh interpreter: nothing inherited but what is pickled) solve the
    cases, the measured-stress-like function field included; every field, scalar and counter is identical."""
    names = ["annular", "chute", "planar", "stress-field-function", "stress-field-sampled"]
    cases = [CASES[n] for n in names]
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(max_workers=2, mp_context=context) as pool:
        remote = list(pool.map(ngflow.solve, cases))
        worker_pids = set(pool.map(_pid, range(4)))
    assert os.getpid() not in worker_pids
    for name, case, res in zip(names, cases, remote):
        assert res.success, name
        assert_same_solution(res, ngflow.solve(case))
        assert_same(res.case, case, name)
