"""MPI ranks measured: one DEM case run with 1 and with 2 ranks from the same settled state, as ngflow runs it.

The case (default: a homogeneous shear of 3,000 spheres, L = W = 12 d, V = 1, the 3D units of docs/dem.md)
is settled for ``--settle`` time units on one rank; then the same chunk of ``--time`` time units is run from
that restart file ``--repeats`` times for each rank count, alternating (1, 2, 1, 2, ...), with
:func:`ngflow.dem.run.run_lammps` -- ``lmp`` for one rank, ``mpiexec -n N lmp`` for more, exactly as
``ngflow dem run --ranks N`` does. Printed per run: ranks, wall seconds, particle-steps per second (atoms x
steps / wall time) and LAMMPS's own ``Matom-step/s``; then the medians, the rate per rank and the speed-up,
with ``uptime``'s load before and after (the machine may be shared: the speed-up is only meaningful when
the load leaves the cores free).

Run::

    nice -n 19 python examples/dem/mpi_scaling.py [--grains 3000] [--time 3] [--settle 4] [--repeats 2]
        [--ranks 2] [--dir /tmp/ngflow-mpi]

Reference: docs/dem.md, section "MPI ranks".
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess


def main(argv=None) -> dict:
    from ngflow.dem.cases import case_from_dict
    from ngflow.dem.packing import initial_packing
    from ngflow.dem.lammps_input import chunk_steps, input_script, write_inputs
    from ngflow.dem.run import run_lammps

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grains", type=int, default=3000)
    ap.add_argument("--length", type=float, default=12.0)
    ap.add_argument("--time", type=float, default=3.0)
    ap.add_argument("--settle", type=float, default=4.0)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--dir", default="/tmp/ngflow-mpi")
    args = ap.parse_args(argv)

    case = case_from_dict({"name": "mpi-shear-3d", "geometry": "planar_shear", "dimension": 3, "seed": 7,
                           "grains": {"count": args.grains},
                           "cell": {"length": args.length, "width": args.length, "wall_speed": 1.0},
                           "run": {"sample_interval": 0.2}})
    folder = os.path.abspath(args.dir)
    os.makedirs(folder, exist_ok=True)
    write_inputs(case, folder)
    atoms = initial_packing(case).diameter.size
    settle, _ = chunk_steps(case, args.settle)
    steps, _ = chunk_steps(case, args.time)
    with open(os.path.join(folder, "in-settle.lammps"), "w", encoding="utf-8") as fh:
        fh.write(input_script(case, 0, settle, restart_in=None, restart_out="settled.restart", series="s0.txt"))
    run_lammps("in-settle.lammps", folder, "log-settle.lammps")
    load_before = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    runs = []
    for k in range(args.repeats):
        for ranks in (1, args.ranks):
            name = f"in-r{ranks}-{k}.lammps"
            with open(os.path.join(folder, name), "w", encoding="utf-8") as fh:
                fh.write(input_script(case, 1, steps, restart_in="settled.restart",
                                      restart_out=f"r{ranks}-{k}.restart", series=f"s-r{ranks}-{k}.txt"))
            info = run_lammps(name, folder, f"log-r{ranks}-{k}.lammps", ranks=ranks)
            rate = atoms * steps / info["seconds"]
            runs.append({"ranks": ranks, "seconds": info["seconds"], "rate": rate,
                         "lammps_rate": info["atom_steps_per_second"]})
            print(f"ranks {ranks}: {info['seconds']:.2f} s wall, {rate / 1e6:.2f} M particle-steps/s "
                  f"(LAMMPS: {(info['atom_steps_per_second'] or 0) / 1e6:.2f} M)", flush=True)
    load_after = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    med = {r: statistics.median(x["lammps_rate"] or x["rate"] for x in runs if x["ranks"] == r)
           for r in (1, args.ranks)}
    speedup = med[args.ranks] / med[1]
    print(f"{atoms} atoms, {steps} steps per run; load before: {load_before}; after: {load_after}")
    print(f"median: 1 rank {med[1] / 1e6:.2f} M/s; {args.ranks} ranks {med[args.ranks] / 1e6:.2f} M/s "
          f"({med[args.ranks] / args.ranks / 1e6:.2f} M/s per rank); speed-up {speedup:.2f}")
    return {"atoms": atoms, "steps": steps, "runs": runs, "median": med, "speedup": speedup,
            "load": [load_before, load_after]}


if __name__ == "__main__":
    main()
