"""The fluidity solve on MPI ranks gives the answer of one rank, and the 1D solution (docs/fem-mpi.md).

Each test launches ``mpiexec -n N`` in a subprocess (the MPICH wheel's, beside this Python): a worker
script solves two cases with ``comm=MPI.COMM_WORLD`` and rank 0 prints what every rank got as JSON.

* annulus ``10 <= r <= 20``, ``mu = S (R/r)**2``, ``S = 0.4``, P2, inner wall local, outer zero flux: the
  1D polar solution (``AnnularShear(outer_wall="zero_flux")``);
* strip ``0 <= x <= 2``, ``0 <= y <= 20`` across planar shear with gravity, ``mu = S/(1 + w y)``,
  ``P = 1 + w y``, ``S = 0.5``, ``w = 0.05``, P2, moving wall local, fixed wall zero flux: the 1D
  ``PlanarShear`` solution;
* the meridian section ``10 <= r <= 20``, ``0 <= z <= 2`` of the annular cell, ``coordinates="axisymmetric"``,
  the annulus's field and walls: the same 1D polar solution.

NGSolve's rank 0 holds no elements, so 2 ranks put the whole mesh on rank 1 and 3 ranks are the first run
with two parts (an interface, BDDC across it): both are compared with 1 rank. The conjugate-gradient
tolerance is 1e-12 so that the preconditioners' different iterates agree far below the discretisation
error. Measured (6 844, 713 and 353 dofs; 19, 18 and 17 BDDC iterations on 1, 2 and 3 ranks): scalars
and point values agree to 3e-15 relative, the errors against the 1D solutions (1.3e-4, 2.1e-6, 4.3e-5) to
2e-11; the test allows 1e-10 and 1e-8.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap

import pytest

pytest.importorskip("ngsolve", reason="the finite-element solver needs NGSolve (pip install 'ngflow[fem]')")
pytest.importorskip("mpi4py", reason="the MPI solve needs mpi4py (pip install 'ngflow[mpi]')")

# the mpiexec of the MPICH wheel that mpi4py was installed against, beside this interpreter, else PATH's
MPIEXEC = shutil.which("mpiexec", path=os.pathsep.join([os.path.dirname(sys.executable), os.environ.get("PATH", "")]))
pytestmark = pytest.mark.skipif(MPIEXEC is None, reason="no mpiexec (pip install 'ngflow[mpi]' brings MPICH's)")

TIMEOUT = 120   # seconds per launch; a rank waiting in a collective call forever fails the test, not CI

WORKER = textwrap.dedent('''
    import json
    import numpy as np
    from scipy.interpolate import CubicSpline
    from mpi4py import MPI
    import ngsolve
    from ngsolve import IfPos
    import ngflow
    from ngflow import fem

    comm = MPI.COMM_WORLD
    R, S = 10.0, 0.4
    H, W, SP = 20.0, 0.05, 0.5

    def reference(case):
        res = ngflow.solve(case, points=4000)
        return CubicSpline(res.x, res.fluidity)

    def solve(problem, **options):
        return ngflow.solve(problem, order=2, tol=1e-12, comm=comm, **options)

    def report(res, ref, points):
        out = {"success": res.success, "status": res.status, "niter": res.niter, "residual": res.residual,
               "preconditioner": res.extra["preconditioner"], "scalars": res.scalars,
               "error": res.compare(ref), "values": res.evaluate(points).tolist()}
        return out

    annulus_1d = reference(ngflow.AnnularShear(radius=R, wall_stress=S, outer_wall="zero_flux"))
    annulus = fem.FluidityProblem(fem.geometry.annulus(R, 2 * R), mu=lambda x, y: S * R * R / (x * x + y * y),
                                  boundary={"inner": "local", "outer": "zero_flux"})
    strip_1d = reference(ngflow.PlanarShear(height=H, weight=W, wall_stress=SP, bottom_wall="zero_flux"))
    strip = fem.FluidityProblem(fem.geometry.rectangle(0.0, 2.0, 0.0, H, names={"bottom": "moving", "top": "fixed"}),
                                mu=lambda x, y: SP / (1.0 + W * y), pressure=lambda x, y: 1.0 + W * y,
                                boundary={"moving": "local", "fixed": "zero_flux"})
    section = fem.FluidityProblem(fem.geometry.annular_section(R, 2 * R, 2.0), mu=lambda r, z: S * R * R / (r * r),
                                  coordinates="axisymmetric", boundary={"inner": "local", "outer": "zero_flux"})
    ring = [[10.5, 0.0], [0.0, 12.0], [-9.0, -9.0], [14.2, -3.1]]
    meridian = [[10.5, 0.3], [12.0, 1.0], [15.1, 1.7], [19.5, 0.1]]
    column = [[1.0, 0.5], [0.3, 4.0], [1.7, 11.0], [1.0, 19.5]]
    out = {"ranks": comm.size,
           "annulus": report(solve(annulus, maxh=1.5, refinements=1), lambda x, y: annulus_1d(np.hypot(x, y)),
                             ring),
           "strip": report(solve(strip, maxh=1.0, refinements=1), lambda x, y: strip_1d(y), column),
           "section": report(solve(section, maxh=1.0, refinements=1), lambda r, z: annulus_1d(r), meridian),
           "section_1d": annulus_1d(np.array(meridian)[:, 0]).tolist(),
           "annulus_1d": annulus_1d(np.hypot(*np.array(ring).T)).tolist(),
           "strip_1d": strip_1d(np.array(column)[:, 1]).tolist()}
    res = solve(annulus, maxh=3.0)
    serial_mesh = ngsolve.Mesh(fem.geometry.annulus(R, 2 * R).GenerateMesh(maxh=3.0))   # this rank's own
    psi = ngsolve.GridFunction(ngsolve.H1(serial_mesh, order=1))
    refused = {}
    for name, call in (("vertex arrays", lambda: res.fluidity), ("vtu", lambda: res.to_vtu("never.vtu")),
                       ("negative mu", lambda: solve(annulus.replace(mu=lambda x, y: IfPos(x - 13, -1.0, 0.4)),
                                                     maxh=2.0)),
                       ("grid function", lambda: solve(annulus.replace(mu=psi), maxh=3.0))):
        try:
            call()
            refused[name] = None
        except Exception as exc:
            refused[name] = f"{type(exc).__name__}: {exc}"
    out["refused"] = refused
    every = comm.gather(json.dumps(out, sort_keys=True))
    if comm.rank == 0:
        out["same_on_every_rank"] = len(set(every)) == 1
        print("RESULT " + json.dumps(out), flush=True)
''')


def _launch(args, n, cwd):
    cmd = [MPIEXEC, "-n", str(n), sys.executable, *args]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=TIMEOUT, cwd=cwd, env=env)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The worker's output on 1, 2 and 3 ranks."""
    folder = tmp_path_factory.mktemp("mpi")
    script = folder / "worker.py"
    script.write_text(WORKER)
    results = {}
    for n in (1, 2, 3):
        out = _launch([str(script)], n, folder)
        assert out.returncode == 0, out.stderr[-3000:]
        line = [s for s in out.stdout.splitlines() if s.startswith("RESULT ")]
        assert len(line) == 1, (out.stdout[-2000:], out.stderr[-2000:])
        results[n] = json.loads(line[0][len("RESULT "):])
    return results


def _close(a, b, rtol):
    return abs(a - b) <= rtol * max(abs(a), abs(b))


@pytest.mark.parametrize("n", [2, 3])
@pytest.mark.parametrize("case", ["annulus", "strip", "section"])
def test_n_ranks_give_the_answer_of_one_rank(runs, n, case):
    one, many = runs[1][case], runs[n][case]
    assert runs[n]["ranks"] == n and runs[1]["ranks"] == 1   # not n singletons of a mismatched mpiexec
    assert runs[n]["same_on_every_rank"]
    assert many["success"] and many["status"] == one["status"] == 1
    assert many["preconditioner"] == "bddc"
    assert many["residual"] < 1e-11 and one["residual"] < 1e-11
    assert abs(many["niter"] - one["niter"]) <= 3, (one["niter"], many["niter"])
    for key in ("ndof", "vertices", "elements"):
        assert many["scalars"][key] == one["scalars"][key], key
    for key in ("max_fluidity", "mean_fluidity", "measure"):
        assert _close(many["scalars"][key], one["scalars"][key], 1e-10), (key, one["scalars"][key],
                                                                          many["scalars"][key])
    for key in ("l2", "relative_l2", "max"):
        assert _close(many["error"][key], one["error"][key], 1e-8), (key, one["error"], many["error"])
    for a, b in zip(one["values"], many["values"]):
        assert _close(a, b, 1e-10), (one["values"], many["values"])


@pytest.mark.parametrize("case", ["annulus", "strip", "section"])
def test_the_distributed_solve_is_the_1d_solution(runs, case):
    """P2 after one refinement, relative L2 error measured 1.3e-4 (annulus, maxh 1.5), 2.1e-6 (strip) and
    4.3e-5 (the axisymmetric section against the 1D polar solution: the weight r, reduced)."""
    bound = {"annulus": 2e-4, "strip": 1e-5, "section": 1e-4}[case]
    for n in (1, 2, 3):
        res = runs[n][case]
        assert res["error"]["relative_l2"] < bound, (n, res["error"])
        exact = runs[n][f"{case}_1d"]
        scale = max(abs(v) for v in exact)
        for value, ref in zip(res["values"], exact):
            assert abs(value - ref) < 50 * bound * scale, (n, res["values"], exact)


def test_what_is_not_gathered_is_refused_on_every_rank_with_the_reason(runs):
    for n in (2, 3):
        refused = runs[n]["refused"]
        assert refused["vertex arrays"].startswith("NotImplementedError: under MPI each rank holds part")
        assert refused["vtu"].startswith("NotImplementedError: under MPI each rank holds part")
        assert refused["negative mu"].startswith("InputError: mu must be finite and >= 0 on the domain")
        assert refused["grid function"] == ("InputError: mu contains a grid function, which lives on its own "
                                            "mesh: solve without comm, giving that ngsolve.Mesh as the problem's "
                                            "geometry with refinements=0")
        assert runs[n]["same_on_every_rank"]   # the messages too: no rank left waiting


CASE = """
kind = "fluidity"
label = "annulus"

[geometry]
shape = "annulus"
inner_radius = 10.0
outer_radius = 20.0

[fluidity]
mu = "0.4 * 100 / (x*x + y*y)"

[boundary]
inner = "local"

[solve]
order = 2
maxh = 2.0
refinements = 1
tol = 1e-12
"""


def test_the_documented_command_writes_the_same_scalars_on_2_ranks_as_on_1(tmp_path):
    case = tmp_path / "ring.toml"
    case.write_text(CASE)
    docs = {}
    for n in (1, 2):
        out = _launch(["-m", "ngflow.commands.fem_mpi", str(case), "--out", str(tmp_path / f"out{n}")], n, tmp_path)
        assert out.returncode == 0, out.stderr[-3000:]
        assert out.stdout.count("ndof = ") == 1   # rank 0 alone prints
        files = sorted(os.listdir(tmp_path / f"out{n}"))
        assert files == ["case.toml", "scalars.csv", "scalars.json"]
        docs[n] = json.loads((tmp_path / f"out{n}" / "scalars.json").read_text())
    assert docs[1]["ranks"] == 1 and docs[2]["ranks"] == 2
    assert docs[2]["success"] and docs[2]["status"] == 1
    for key, value in docs[1]["scalars"].items():
        if key != "ranks":
            assert _close(docs[2]["scalars"][key], value, 1e-10), key
    # the console command's path (python -m ngflow = the ngflow program)
    again = _launch(["-m", "ngflow", "fem-mpi", str(case), "--out", str(tmp_path / "out2")], 2, tmp_path)
    assert again.returncode == 2
    assert again.stderr.strip().splitlines()[-1] == (f"ngflow fem-mpi: error: --out {tmp_path / 'out2'} exists "
                                                     f"and is not empty; choose another folder or pass --force")
