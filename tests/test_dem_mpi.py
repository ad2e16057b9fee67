"""MPI ranks (``ngflow dem run --ranks N``): the command ngflow launches, the rate it reads back, and a tiny
LAMMPS case (200 disks, planar shear, 2 x 10 time units + 1 with dumps; skipped without ``lmp``) run with 1 and
with 2 ranks: the 2-rank run is decomposed over 2 MPI tasks, keeps every grain, drives the wall exactly, gives
the 1-rank time series to the digits written at first (a different decomposition only reorders sums; in a
trial every column agreed to all 8 written digits until t = 8, and the restart at t = 10, with its new
neighbour order, let the trajectories part, as any perturbation of a packing does), and, after the restart,
the same averages (kinetic energy, wall stresses, gap) within their block errors.
"""

import math
import os
import stat

import numpy as np
import pytest

from ngflow.dem.cases import FLOW, MOVING_WALL, case_from_dict
from ngflow.dem.run import run_lammps


def _script(path, text):
    path.write_text("#!/bin/sh\n" + text)
    path.chmod(path.stat().st_mode | stat.S_IXUSR)
    return str(path)


def test_ranks_launch_mpiexec_beside_lmp_and_read_the_rate(tmp_path):
    """With ranks = 2 ngflow runs ``mpiexec -n 2 <lmp> -in SCRIPT -log LOG -nocite`` with the mpiexec beside
    lmp (a stand-in pair of scripts records the command line); the rate is read from LAMMPS's Performance
    line whatever its prefix (849.496 katom-step/s on a loaded machine: 8.49496e5, which the first version,
    looking for Matom only, lost), and the version from its banner."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    lmp = _script(bin_dir / "lmp", 'echo "LAMMPS (22 Jul 2025 - Update 1)"\n'
                  'echo "Performance: 108697.303 tau/day, 3539.567 timesteps/s, 849.496 katom-step/s"\n')
    _script(bin_dir / "mpiexec", f'printf "%s\\n" "$@" > {tmp_path}/argv\nshift 2\nexec "$@"\n')
    info = run_lammps("in.x", str(tmp_path), "log.x", lmp=lmp, ranks=2)
    assert (tmp_path / "argv").read_text().split() == ["-n", "2", lmp, "-in", "in.x", "-log", "log.x", "-nocite"]
    assert info["atom_steps_per_second"] == pytest.approx(849.496e3, rel=1e-12)
    assert info["version"] == "22 Jul 2025 - Update 1"
    _script(bin_dir / "lmp", 'echo "Performance: 1.5 tau/day, 2 timesteps/s, 6.283 Matom-step/s"\n')
    assert run_lammps("in.x", str(tmp_path), "log.x", lmp=lmp)["atom_steps_per_second"] == pytest.approx(6.283e6)


def test_bad_ranks_are_refused(tmp_path, capsys):
    """ranks < 1 is refused before anything runs: run_case raises InputError naming ranks; the CLI's
    --ranks 0 prints one line naming --ranks and its range and exits 2."""
    from ngflow.cli import main
    from ngflow.dem.run import run_case
    from ngflow.errors import InputError

    with pytest.raises(InputError, match="ranks"):
        run_case(case_from_dict(_CASE), tmp_path / "run", ranks=0)
    assert not (tmp_path / "run").exists()
    (tmp_path / "c.toml").write_text('geometry = "planar_shear"\n')
    with pytest.raises(SystemExit) as info:
        main(["dem", "run", str(tmp_path / "c.toml"), "--ranks", "0"])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--ranks" in err[0] and "[1, 4096]" in err[0]


# ---------------------------------------------------------------------------------------------------------
# 1 and 2 ranks of one tiny case
# ---------------------------------------------------------------------------------------------------------
from test_dem import _lmp  # noqa: E402  (the lmp program, or a skip with the reason)

_CASE = {"geometry": "planar_shear", "seed": 2, "grains": {"count": 200}, "contact": {"restitution": 0.2},
         "cell": {"length": 20.0, "wall_speed": 1.0},
         "run": {"chunk_time": 10.0, "max_time": 20.0, "sample_interval": 0.2}, "steady": {"window": 100.0},
         "average": {"time": 1.0, "dump_interval": 0.2, "blocks": 5}}


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """The same case run with 1 and 2 ranks (the steady window is longer than the run, so both settle for
    ``run.max_time`` = 20 in two chunks, then average 1 with dumps)."""
    exe = _lmp()
    from ngflow.dem.run import read_series, run_case

    case = case_from_dict(_CASE)
    base = tmp_path_factory.mktemp("mpi")
    out = {}
    for ranks in (1, 2):
        rec = run_case(case, base / f"ranks{ranks}", lmp=exe, ranks=ranks)
        out[ranks] = (rec, read_series(rec.folder))
    return case, out


def _block_mean(x, blocks=5):
    parts = [p.mean() for p in np.array_split(np.asarray(x), blocks)]
    return float(np.mean(parts)), float(np.std(parts, ddof=1) / math.sqrt(blocks))


def test_two_ranks_run_on_two_tasks_and_keep_every_grain(two_runs):
    """Every chunk's log of the 2-rank run reports a 2-task processor grid and the 1-rank run's a 1-task one;
    both ran the same steps; every dumped frame of both holds every atom with the same masses, and the
    moving wall's grains move at the wall speed V = 1 exactly (to the dump's 10 digits)."""
    from ngflow.dem.coarse import read_dump

    case, out = two_runs
    grids = {1: "1 by 1 by 1 MPI processor grid", 2: "by 2 by 1 MPI processor grid"}
    masses = {}
    for ranks, (rec, _) in out.items():
        assert [c["steps"] for c in rec.chunks] == [c["steps"] for c in out[1][0].chunks]
        for k in range(len(rec.chunks)):
            log = open(os.path.join(rec.folder, f"log-{k:03d}.lammps"), encoding="utf-8").read()
            assert grids[ranks] in log and f"with {ranks} MPI tasks" in log
        frames = [fr for d in rec.dumps for fr in read_dump(os.path.join(rec.folder, d))]
        assert len(frames) >= 5
        for fr in frames:
            c = fr.columns
            assert np.array_equal(np.sort(c["id"]), np.arange(1, c["id"].size + 1))
            wall = c["type"] == MOVING_WALL
            assert c["vx"][wall] == pytest.approx(case.wall_speed, rel=1e-10)
        c = frames[-1].columns
        masses[ranks] = c["mass"][np.argsort(c["id"])]
        assert c["id"].size == (c["type"] == FLOW).sum() + (c["type"] != FLOW).sum() > case.grains
    assert np.array_equal(masses[1], masses[2])


def test_two_ranks_give_the_one_rank_series_until_the_first_restart(two_runs):
    """Over the first 3 time units the 2-rank time series equals the 1-rank one in every column to 1e-5
    relative (the file has 8 digits; a trial agreed to all of them until t = 8): the decomposition reorders
    force sums only. Both start from the same data file, so this holds whatever the load."""
    case, out = two_runs
    (_, s1), (_, s2) = out[1], out[2]
    assert np.array_equal(s1["step"], s2["step"])
    early = s1["time"] < 3.0
    assert early.sum() >= 14
    for q in ("kinetic_energy", "wall_shear_stress", "wall_normal_stress", "centre_velocity", "gap"):
        assert s2[q][early] == pytest.approx(s1[q][early], rel=1e-5, abs=1e-9), q


def test_two_ranks_give_the_same_averages(two_runs):
    """After the first restart (10 < t <= 20) the two runs' trajectories differ, but their means agree: for
    kinetic energy, the wall's shear and normal stress and the gap, |m_1 - m_2| < 3 combined 5-block errors;
    the pressure-controlled wall's normal stress is 1 within 3 block errors in both."""
    case, out = two_runs
    (_, s1), (_, s2) = out[1], out[2]
    later = (s1["time"] > 10.0) & (s1["time"] <= 20.0)
    assert later.sum() >= 40
    for q in ("kinetic_energy", "wall_shear_stress", "wall_normal_stress", "gap"):
        (m1, e1), (m2, e2) = _block_mean(s1[q][later]), _block_mean(s2[q][later])
        assert abs(m1 - m2) < 3 * math.hypot(e1, e2), q
    for s in (s1, s2):
        m, e = _block_mean(s["wall_normal_stress"][later])
        assert abs(m - 1.0) < 3 * e
