"""Run control of a DEM case: ``lmp`` in chunks from saved states, progress, and steady-state detection.

A run folder holds ``case.toml``, ``data.lammps``, one ``in-NNN.lammps`` / ``log-NNN.lammps`` /
``series-NNN.txt`` per chunk, the latest restart file and ``state.json`` (the chunks done; rewritten whole
after each chunk). A run is resumed from it: a chunk that did not finish is run again from the state the
previous one saved. The settling phase runs chunks of ``run.chunk_time`` until the time series is steady
(:func:`detect_steady`) or ``run.max_time`` is reached; the averaging phase then runs ``average.time`` more
with particle dumps, which :mod:`ngflow.dem.coarse` turns into profiles.
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
import shutil
import subprocess
import time as _time
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import InputError, NgflowError, check_int
from .cases import DemCase
from .lammps_input import SERIES_COLUMNS, chunk_steps, input_script, write_inputs

__all__ = ["find_lmp", "run_lammps", "run_case", "detect_steady", "SteadyReport", "read_series", "RunRecord",
           "LammpsError", "STEADY_QUANTITIES"]

log = logging.getLogger(__name__)

#: The time-series columns the steady-state test watches.
STEADY_QUANTITIES = ("kinetic_energy", "wall_shear_stress", "centre_velocity", "gap")
_STATE = "state.json"


class LammpsError(NgflowError, RuntimeError):
    """``lmp`` failed; the message carries its ``ERROR`` line and the log file."""


def find_lmp(lmp: str | None = None) -> str:
    """The ``lmp`` executable: ``lmp`` if given (a path or a name on ``PATH``), else ``lmp`` beside the
    running Python (a venv's ``bin/``), else on ``PATH``. Raises :class:`InputError` if there is none."""
    import sys

    candidates = [lmp] if lmp else [os.path.join(os.path.dirname(sys.executable), "lmp"), "lmp"]
    for c in candidates:
        found = shutil.which(c)
        if found:
            return found
    raise InputError(f"lmp (LAMMPS) not found{' as ' + repr(lmp) if lmp else ''}; install the extra: "
                     "pip install 'ngflow[dem]' (or pass --lmp PATH)")


def run_lammps(script: str, folder: str, log_name: str, *, lmp: str | None = None, ranks: int = 1,
               total_steps: int | None = None, progress=None) -> dict:
    """Run one LAMMPS input script file in ``folder``; return ``{"version", "seconds", "steps_per_second"}``.

    Parameters
    ----------
    script : str
        Input file name (in ``folder``).
    log_name : str
        Log file name (``-log``); the screen output is read line by line for the progress.
    lmp : str, optional
        The executable (:func:`find_lmp`).
    ranks : int
        MPI ranks: more than 1 runs ``mpiexec -n ranks lmp`` (the ``mpiexec`` beside ``lmp``, else on PATH).
    total_steps : int, optional
        Steps of the run, to turn thermo lines into a fraction for ``progress(fraction)``.

    Raises
    ------
    LammpsError
        Non-zero exit, with LAMMPS's ``ERROR`` line and the log's path.
    """
    exe = find_lmp(lmp)
    cmd = [exe, "-in", script, "-log", log_name, "-nocite"]
    if ranks > 1:
        mpiexec = shutil.which(os.path.join(os.path.dirname(exe), "mpiexec")) or shutil.which("mpiexec")
        if mpiexec is None:
            raise InputError("ranks > 1 needs mpiexec (from the 'lammps[mpi]' extra); none found")
        cmd = [mpiexec, "-n", str(ranks), *cmd]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    start = _time.perf_counter()
    first_step = version = perf_line = None
    tail: list = []
    with subprocess.Popen(cmd, cwd=folder, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          env=env) as proc:
        try:
            for line in proc.stdout:
                tail = (tail + [line])[-30:]
                if "atom-step/s" in line:
                    perf_line = line
                if version is None and line.startswith("LAMMPS ("):
                    version = line.strip()[len("LAMMPS ("):-1]
                fields = line.split()
                if progress is not None and total_steps and fields and fields[0].isdigit() and len(fields) > 2:
                    step = int(fields[0])
                    first_step = step if first_step is None else first_step
                    progress(min(1.0, (step - first_step) / total_steps))
            code = proc.wait()
        except BaseException:          # an interrupt: stop LAMMPS too (this process group's child only)
            proc.kill()
            proc.wait()
            raise
    seconds = _time.perf_counter() - start
    if code != 0:
        errors = [ln.strip() for ln in tail if "ERROR" in ln]
        raise LammpsError(f"lmp failed (exit {code}) on {os.path.join(folder, script)}: "
                          f"{errors[-1] if errors else tail[-1].strip() if tail else 'no output'}; "
                          f"see {os.path.join(folder, log_name)}")
    perf = None
    # LAMMPS scales the unit to the rate: katom-step/s below 1e6 (a loaded machine, several ranks)
    m = re.search(r"([0-9.]+) ([kMG]?)atom-step/s", perf_line or "")
    if m:
        perf = float(m.group(1)) * {"": 1.0, "k": 1e3, "M": 1e6, "G": 1e9}[m.group(2)]
    return {"version": version, "seconds": seconds, "atom_steps_per_second": perf}


# ---------------------------------------------------------------------------------------------------------
# time series and steady state
# ---------------------------------------------------------------------------------------------------------
def read_series(folder, chunks: int | None = None) -> dict:
    """The time series of a run folder's chunks, concatenated in step order.

    Parameters
    ----------
    folder : str or path
    chunks : int, optional
        Read only ``series-000.txt`` .. ``series-<chunks - 1>.txt`` (the chunks ``state.json`` records as done:
        the file of a chunk interrupted half-way is left out until that chunk is run again); default all.

    Returns
    -------
    dict
        Column name -> array: ``step`` and :data:`SERIES_COLUMNS`.
    """
    folder = os.fspath(folder)
    rows: dict = {}
    names = sorted(f for f in os.listdir(folder) if re.fullmatch(r"series-\d{3}\.txt", f))
    if chunks is not None:
        names = [n for n in names if int(n[7:10]) < chunks]
    for name in names:
        path = os.path.join(folder, name)
        with open(path, encoding="utf-8") as fh:
            lines = [ln for ln in fh if ln.strip() and not ln.startswith("#")]
        if not lines:
            continue
        try:
            data = np.array([[float(v) for v in ln.split()] for ln in lines])
        except ValueError:
            raise InputError(f"{path}: a row of the time series is not numbers (a truncated file?)") from None
        if data.ndim != 2 or data.shape[1] != 1 + len(SERIES_COLUMNS):
            raise InputError(f"{path}: expected {1 + len(SERIES_COLUMNS)} columns in every row")
        for r in data:
            rows[int(r[0])] = r
    if not rows:
        return {"step": np.zeros(0), **{c: np.zeros(0) for c in SERIES_COLUMNS}}
    table = np.array([rows[k] for k in sorted(rows)])
    out = {"step": table[:, 0].astype(np.int64)}
    out.update({c: table[:, i + 1] for i, c in enumerate(SERIES_COLUMNS)})
    return out


@dataclass(frozen=True)
class SteadyReport:
    """The verdict of :func:`detect_steady`.

    Attributes
    ----------
    steady : bool
        Every watched quantity passed.
    since : float or None
        Start of the windows tested (the time from which the series is steady), if steady.
    reason : str
        One line: why (not).
    quantities : dict
        Per quantity: ``window_means``, ``standard_error`` (of one window mean), ``drift`` (change of the
        fitted line over the windows), ``allowed`` (tolerance times the drift's standard error), ``passed``.
    """

    steady: bool
    since: float | None
    reason: str
    quantities: dict

    def to_dict(self) -> dict:
        return asdict(self)


def detect_steady(time, series: dict, window: float, windows: int = 3, tolerance: float = 3.0,
                  blocks: int = 5) -> SteadyReport:
    """Whether a time series has reached a statistically steady state.

    The last ``windows * window`` of the series is cut into ``windows`` windows of ``blocks`` blocks each.
    For each quantity the drift is the change over the span of the least-squares line through the window
    means ``m_k``, ``D = b (windows - 1)``; its standard error follows from that of a window mean,
    ``s = sigma_B / sqrt(blocks)``, with ``sigma_B`` the spread of all ``windows * blocks`` block means about
    their own window's mean (pooled, so that a few windows still give a usable spread; blocks longer than the
    correlation time make it honest). The quantity is steady when ``|D| <= tolerance * se(D)``: the drift over
    the last windows is within the noise of their means. A quantity that does not vary at all (a static
    case's centre velocity, to 1e-12 of its scale) passes.

    Parameters
    ----------
    time : array, shape (n,)
        Sample times, increasing.
    series : dict of str -> array, shape (n,)
        The quantities to test.
    window : float
        Window length, same unit as ``time``.
    windows : int
        Number of windows (>= 2).
    tolerance : float
        Allowed drift in standard errors.
    blocks : int
        Blocks per window (>= 2).

    Returns
    -------
    SteadyReport
    """
    t = np.asarray(time, dtype=float)
    if t.size == 0 or t[-1] - t[0] < windows * window * (1 - 1e-9):
        span = 0.0 if t.size == 0 else t[-1] - t[0]
        return SteadyReport(False, None, f"series spans {span:.4g}, shorter than {windows} windows of {window:g}",
                            {})
    start = t[-1] - windows * window
    edges = start + window * np.arange(windows + 1)
    k = np.arange(windows, dtype=float)
    lever = (windows - 1) / math.sqrt(np.sum((k - k.mean()) ** 2))   # se(D) = s * lever
    results, failed = {}, []
    for name, values in series.items():
        y = np.asarray(values, dtype=float)
        means, deviations = [], []
        for j in range(windows):
            sel = (t > edges[j]) & (t <= edges[j + 1] + 1e-12 * window)
            yj = y[sel]
            if yj.size < blocks:
                return SteadyReport(False, None, f"window {j} has {yj.size} samples, fewer than {blocks} blocks "
                                    f"(sample the series more often)", {})
            bmeans = np.array([b.mean() for b in np.array_split(yj, blocks)])
            means.append(float(yj.mean()))
            deviations.append(bmeans - bmeans.mean())
        m = np.array(means)
        sigma_b = float(np.sqrt(np.sum(np.concatenate(deviations) ** 2) / (windows * (blocks - 1))))
        se = sigma_b / math.sqrt(blocks)
        drift = float(np.polyfit(k, m, 1)[0] * (windows - 1))
        allowed = tolerance * se * lever
        scale = max(float(np.abs(m).max()), 1e-300)
        ok = bool(abs(drift) <= allowed or abs(drift) <= 1e-12 * scale)
        results[name] = {"window_means": means, "standard_error": se, "drift": drift, "allowed": allowed,
                         "passed": ok}
        if not ok:
            failed.append(f"{name} drifts {drift:.3g} (allowed {allowed:.3g})")
    if failed:
        return SteadyReport(False, None, "not steady: " + "; ".join(failed), results)
    return SteadyReport(True, float(start), f"steady since t = {start:.6g}: every drift within {tolerance:g} "
                        f"standard errors over the last {windows} windows of {window:g}", results)


# ---------------------------------------------------------------------------------------------------------
# the run
# ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RunRecord:
    """What :func:`run_case` did.

    Attributes
    ----------
    folder : str
    lammps_version : str
    steady : dict
        :meth:`SteadyReport.to_dict` of the last test of the settling phase.
    settle_time, average_start, average_end : float
        Time settled, and the averaging window [sqrt(m/P)].
    dumps : list of str
        Particle dump files of the averaging phase (in ``folder``).
    chunks : list of dict
        Per chunk: phase, steps, wall seconds, particle-steps per second.
    """

    folder: str
    lammps_version: str
    steady: dict
    settle_time: float
    average_start: float
    average_end: float
    dumps: list
    chunks: list


def _read_state(folder: str) -> dict:
    path = os.path.join(folder, _STATE)
    if not os.path.exists(path):
        return {"chunks": [], "steady": None}
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def _write_state(folder: str, state: dict) -> None:
    from ..io.atomic import write_atomic

    write_atomic(os.path.join(folder, _STATE), json.dumps(state, indent=1) + "\n")


def run_case(case: DemCase, folder, *, lmp: str | None = None, ranks: int = 1, resume: bool = False,
             progress=None) -> RunRecord:
    """Run ``case`` in ``folder``: settle until steady (or ``run.max_time``), then average with dumps.

    Parameters
    ----------
    case : DemCase
    folder : str or path
        Run folder; created if missing. A non-empty folder is refused unless ``resume`` (then the chunks in
        its ``state.json`` are kept and the run goes on from the last saved state; its ``case.toml`` must
        describe the same case).
    lmp : str, optional
        The ``lmp`` executable (:func:`find_lmp`).
    ranks : int
        MPI ranks per chunk.
    progress : callable, optional
        Called as ``progress(message)`` with one line per chunk and ``progress(message, fraction)`` while a
        chunk runs.

    Returns
    -------
    RunRecord
    """
    from .cases import case_to_toml, load_case

    folder = os.path.abspath(os.fspath(folder))
    ranks = check_int("ranks", ranks, low=1)
    exe = find_lmp(lmp)
    if os.path.isdir(folder) and os.listdir(folder):
        if not resume:
            raise InputError(f"run folder {folder} exists and is not empty; pass resume=True (--resume) to go on "
                             "with it, or choose another folder")
        old = load_case(os.path.join(folder, "case.toml"))
        if case_to_toml(old) != case_to_toml(case):
            raise InputError(f"run folder {folder} holds another case ({old.name}); --resume needs the same case")
    else:
        os.makedirs(folder, exist_ok=True)
        write_inputs(case, folder)
    state = _read_state(folder)
    say = progress or (lambda *a: None)
    dt = case.timestep
    version = state.get("lammps_version", "")

    def elapsed() -> float:
        return steps_done() * dt

    def steps_done(phase=None) -> int:
        return sum(c["steps"] for c in state["chunks"] if phase is None or c["phase"] == phase)

    chunk, sample = chunk_steps(case, case.chunk_time)      # every count a whole number of samples
    settle_target = chunk_steps(case, case.max_time)[0]
    average_target = chunk_steps(case, case.average_time)[0]

    def run_chunk(phase: str, steps: int):
        nonlocal version
        k = len(state["chunks"])
        restart_in = state["chunks"][-1]["restart"] if k else None
        dump = dump_every = None
        if phase == "average":
            dump = f"dump-{k:03d}.txt"
            dump_every = max(1, int(round(case.dump_interval / (sample * dt)))) * sample
        script = input_script(case, k, steps, restart_in=restart_in, restart_out=f"state-{k:03d}.restart",
                              series=f"series-{k:03d}.txt", dump=dump, dump_every=dump_every)
        from ..io.atomic import write_atomic

        write_atomic(os.path.join(folder, f"in-{k:03d}.lammps"), script)
        t0 = elapsed()
        unit = "sqrt(m/P)" if case.dimension == 2 else "sqrt(rho_s d^2/P)"
        say(f"chunk {k} ({phase}): t = {t0:.6g} -> {t0 + steps * dt:.6g} {unit}, {steps} steps")
        info = run_lammps(f"in-{k:03d}.lammps", folder, f"log-{k:03d}.lammps", lmp=exe, ranks=ranks,
                          total_steps=steps,
                          progress=(lambda f: say(f"chunk {k} ({phase})", f)) if progress else None)
        version = info["version"] or version
        state["chunks"].append({"phase": phase, "steps": steps, "restart": f"state-{k:03d}.restart",
                                "dump": dump, "seconds": info["seconds"],
                                "atom_steps_per_second": info["atom_steps_per_second"]})
        state["lammps_version"] = version
        _write_state(folder, state)
        if k >= 2:     # keep the two latest saved states
            old = os.path.join(folder, state["chunks"][k - 2]["restart"])
            if os.path.exists(old):
                os.unlink(old)

    report = None
    if not any(c["phase"] == "average" for c in state["chunks"]):
        while True:
            series = read_series(folder, chunks=len(state["chunks"]))
            if series["time"].size:
                report = detect_steady(series["time"], {q: series[q] for q in STEADY_QUANTITIES},
                                       case.steady_window, case.steady_windows, case.steady_tolerance,
                                       case.steady_blocks)
                state["steady"] = report.to_dict()
                _write_state(folder, state)
                say(f"t = {elapsed():.6g}: {report.reason}")
                if report.steady:
                    break
            if steps_done("settle") >= settle_target:
                say(f"t = {elapsed():.6g} reached run.max_time = {case.max_time:g} without steady state; "
                    "averaging anyway (flagged in the provenance)")
                break
            run_chunk("settle", min(chunk, settle_target - steps_done("settle")))
    settle = steps_done("settle") * dt
    while steps_done("average") < average_target:
        run_chunk("average", min(chunk, average_target - steps_done("average")))
    return RunRecord(folder=folder, lammps_version=version, steady=state.get("steady") or {},
                     settle_time=settle, average_start=settle, average_end=elapsed(),
                     dumps=[c["dump"] for c in state["chunks"] if c["dump"]], chunks=list(state["chunks"]))
