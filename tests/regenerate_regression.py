"""Regenerate ``tests/data/regression.json``: the headline numbers of the paper's flows, cross-checked.

Run from anywhere (the paths are relative to this file)::

    python tests/regenerate_regression.py            # recompute, cross-check, write tests/data/regression.json
    python tests/regenerate_regression.py --check    # recompute and compare with the stored file; write nothing

What is stored
--------------
For each flow of Kamrin & Koval (2012), figs. 2-3, solved by ``ngflow.solve(case)`` at the default mesh
(material ``kk2012-disks``): the scalars (annular: ``mu_wall``; planar: ``mu_wall`` and
``wall_shear_stress``; chute: ``center_velocity``) and the velocity at a few fixed positions (a local
8-point polynomial interpolant of the nodal velocities, converged to < 1e-12 on the default mesh, so that
a change of the mesh moves a sample only by the change of the solution). ``tests/test_regression.py``
checks a fresh solve against these numbers to ``rtol = 1e-9``: the default mesh gives the scalars to
3e-10 or better, so anything that moves them more has changed the discrete problem or broken it. The
velocity samples deep in the slow drives' creep are known less well at the default mesh (up to 8e-9
against the independent solution; 5e-10 at N = 4000, 3e-11 at N = 8000: fourth-order convergence onto
it), so each sample is checked to ``max(1e-9, 2 * its measured error)``, stored with it as ``rtol``.

Why the numbers are right, not only frozen
------------------------------------------
Before writing, every stored number is recomputed by an independent solver written here and nowhere else
(its own material law, its own equations, no ngflow code): ``scipy.integrate.solve_bvp`` (collocation,
residual tolerance ``BVP_TOL``) on the steady law of Kamrin & Koval (2012), eq. (5), with the velocity
carried as one more unknown::

    (1/J) (J g')' = k(mu) (g - g_loc(mu, P)),   J = r (annular) or 1 (planar, chute)
    1/xi**2 = k = (|mu - mu_s| / c)**(2 alpha) / A**2,  c = 2 below yield, 1 above (eq. 4, "kk2012")
    g_loc = max(mu - mu_s, 0) / (b mu) sqrt(P)                         (eqs. 1, 3; 2D disks, m = d = 1)
    annular  R <= r <= 2R:  mu = S (R/r)**2, P = 1,       (v/r)' = -mu g / r,  v(R) = V, v(2R) = 0
    planar   0 <= y <= H:   mu = S / (1 + w y), P = 1 + w y,  v' = -mu g,      v(0) = V, v(H) = 0
    chute    0 <= x <= W/2: mu = w x, P = 1,  g'(0) = 0,      v' = -mu g,      v(W/2) = 0
    g = g_loc at every rough wall; the drive stress S is an unknown parameter where V is given.

The interval is split where ``mu = mu_s`` (``k`` and ``g_loc`` are not smooth there), each piece mapped onto
[0, 1] and joined by continuity of ``g``, ``g'`` and ``v``; ``g`` is scaled by the wall speed so that the slow
drives (V down to 2.5e-4) are solved to the same relative accuracy, and those are reached by continuation
in V. The script refuses to write unless every stored number agrees with the independent one to
``CROSS_CHECK_RTOL`` (1e-6); the solve at tolerance ``BVP_TOL`` is also compared with one at ``10 BVP_TOL``,
and that difference, the independent solver's own error estimate, is recorded too.

Reference: K. Kamrin & G. Koval, Phys. Rev. Lett. 108, 178301 (2012), eqs. (1)-(5), figs. 2-3.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import sys

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
PATH = HERE / "data" / "regression.json"
REGENERATE = "python tests/regenerate_regression.py"
#: Relative tolerance of the regression test (tests/test_regression.py).
RTOL = 1e-9
#: Agreement required between ngflow and the independent solver before anything is written.
CROSS_CHECK_RTOL = 1e-6
#: Residual tolerance of solve_bvp (a few thousand nodes a case with the quadratic map at the yield point).
BVP_TOL = 1e-10
BVP_MAX_NODES = 200_000

#: The paper's 2D disks (Kamrin & Koval 2012), written out here rather than read from ngflow.
MU_S, B, A, ALPHA = 0.26, 1.05, 0.31, 0.6

#: (id, geometry, parameters, velocity sample positions measured from the driving wall / the centre line)
CASES = (
    [(f"annular-R{r:g}-V2.5", "annular", {"radius": float(r), "wall_speed": 2.5}, (2.0, 5.0, 10.0, 20.0))
     for r in (25, 50, 100, 200)]
    + [(f"annular-R50-V{v:g}", "annular", {"radius": 50.0, "wall_speed": v}, (2.0, 5.0, 10.0, 20.0))
       for v in (0.25, 0.025, 0.0025, 0.00025)]
    + [(f"planar-H40-w{w:g}", "planar", {"height": 40.0, "weight": w, "wall_speed": 2.5}, (2.0, 5.0, 10.0, 20.0))
       for w in (0.04, 0.08, 0.16)]
    + [(f"chute-W40-w{w:g}", "chute", {"width": 40.0, "weight": w}, (5.0, 10.0, 15.0, 18.0))
       for w in (0.0175, 0.02, 0.0225)]
)
SCALARS = {"annular": ("mu_wall",), "planar": ("mu_wall", "wall_shear_stress"), "chute": ("center_velocity",)}


# -------------------------------------------------------------------------------------------------------------
# ngflow's numbers
# -------------------------------------------------------------------------------------------------------------
def make_case(geometry: str, parameters: dict):
    """The ngflow flow case for one entry of :data:`CASES`."""
    import ngflow

    cls = {"annular": ngflow.AnnularShear, "planar": ngflow.PlanarShear, "chute": ngflow.VerticalChute}[geometry]
    return cls(**parameters)


def sample_positions(geometry: str, parameters: dict, offsets) -> np.ndarray:
    """Model coordinates of the samples: ``R + offset`` (annular), depth ``offset`` (planar), ``x = offset``
    from the centre line (chute)."""
    base = parameters["radius"] if geometry == "annular" else 0.0
    return base + np.asarray(offsets, dtype=float)


def interpolate(x, values, at, points: int = 8) -> np.ndarray:
    """Values at ``at`` from the ``points`` nodes nearest each position (a local polynomial interpolant).

    On the default mesh (spacing <= 0.05 d near the samples) 6 to 12 points give the same velocity to
    < 1e-12, so the sample depends on the solution, not on where the mesh happens to put its nodes.
    """
    from scipy.interpolate import BarycentricInterpolator

    x, values = np.asarray(x, dtype=float), np.asarray(values, dtype=float)
    out = []
    for x0 in np.atleast_1d(at):
        i = int(np.searchsorted(x, x0))
        lo = min(max(i - points // 2, 0), x.size - points)
        out.append(float(BarycentricInterpolator(x[lo:lo + points], values[lo:lo + points])(x0)))
    return np.array(out)


def ngflow_values(geometry: str, parameters: dict, offsets) -> dict:
    """Scalars and velocity samples of ``ngflow.solve`` at the default mesh."""
    import ngflow

    res = ngflow.solve(make_case(geometry, parameters))
    if not res.success:
        raise RuntimeError(f"ngflow did not solve {geometry} {parameters}: {res.message}")
    at = sample_positions(geometry, parameters, offsets)
    return {"scalars": {k: float(res.scalars[k]) for k in SCALARS[geometry]},
            "velocity": interpolate(res.x, res.velocity, at).tolist()}


# -------------------------------------------------------------------------------------------------------------
# the independent solver (scipy.integrate.solve_bvp; nothing from ngflow)
# -------------------------------------------------------------------------------------------------------------
def inverse_xi_squared(mu):
    """Eq. (4), kk2012 form: ``(|mu - mu_s| / c)**(2 alpha) / A**2``, ``c = 2`` below yield, 1 above."""
    excess = mu - MU_S
    return (np.abs(excess) / np.where(excess < 0.0, 2.0, 1.0)) ** (2.0 * ALPHA) / A ** 2


def local_fluidity(mu, pressure):
    """Eqs. (1), (3) for 2D disks (m = d = 1): ``max(mu - mu_s, 0) / (b mu) * sqrt(P)``."""
    mu = np.asarray(mu, dtype=float)
    excess = np.maximum(mu - MU_S, 0.0)
    return excess / (B * np.where(excess > 0.0, mu, 1.0)) * np.sqrt(pressure)    # 0 below yield, mu = 0 too


class _Piecewise:
    """``y' = f(x, y, p)`` on ``[x_0, x_2]`` split at the yield point ``x_1(p)``, the two pieces stacked into one
    system for solve_bvp and joined by continuity of ``y``.

    Near the yield point ``k ~ |x - x_1|**1.2``, so ``y ~ smooth + c |x - x_1|**3.2``: too rough for the
    collocation's fourth order, and its residual control then refines towards ``x_1`` until rounding wins
    (seen at tolerance 1e-8 for R = 200). Each piece is therefore mapped from ``t in [0, 1]`` quadratically
    in the distance from ``x_1`` (``x = x_1 - L (1 - t)**2`` on the left piece, ``x_1 + L t**2`` on the right),
    which makes the rough term ``t**6.4`` in ``t``.
    """

    def __init__(self, breaks, rhs, bc_left, bc_right, n_state: int):
        self.breaks, self.rhs, self.bc_left, self.bc_right = breaks, rhs, bc_left, bc_right
        self.n = n_state

    @staticmethod
    def _x(xb, j, t):
        """Position and ``dx/dt`` of piece ``j`` at ``t``."""
        if j == 0:
            length = xb[1] - xb[0]
            return xb[1] - length * (1.0 - t) ** 2, 2.0 * length * (1.0 - t)
        length = xb[2] - xb[1]
        return xb[1] + length * t ** 2, 2.0 * length * t

    @staticmethod
    def _t(xb, j, x):
        if j == 0:
            return 1.0 - np.sqrt(np.clip((xb[1] - x) / (xb[1] - xb[0]), 0.0, 1.0))
        return np.sqrt(np.clip((x - xb[1]) / (xb[2] - xb[1]), 0.0, 1.0))

    def _fun(self, t, y, p):
        xb = self.breaks(p)
        out = np.empty_like(y)
        for j in range(2):
            x, dxdt = self._x(xb, j, t)
            block = slice(j * self.n, (j + 1) * self.n)
            out[block] = dxdt * self.rhs(x, y[block], p)
        return out

    def _bc(self, ya, yb, p):
        # piece 0 runs from the left wall (t = 0) to the yield point (t = 1); piece 1 from there (t = 0)
        return np.concatenate([self.bc_left(ya[:self.n], p), self.bc_right(yb[self.n:], p),
                               yb[:self.n] - ya[self.n:]])

    def solve(self, guess, p0, tol: float):
        """Solve from ``guess(x) -> (n_state, len(x))`` and parameters ``p0`` (or None); returns
        ``(evaluate(x) -> (n_state, len(x)), p, nodes)``."""
        from scipy.integrate import solve_bvp

        p0 = None if p0 is None else np.atleast_1d(np.asarray(p0, dtype=float))
        t = np.linspace(0.0, 1.0, 401)
        xb = self.breaks(p0)
        y0 = np.vstack([guess(self._x(xb, j, t)[0]) for j in range(2)])
        if p0 is None:    # solve_bvp calls fun(x, y) and bc(ya, yb) when there are no parameters
            fun, bc = (lambda t_, y: self._fun(t_, y, None)), (lambda ya, yb: self._bc(ya, yb, None))
        else:
            fun, bc = self._fun, self._bc
        sol = solve_bvp(fun, bc, t, y0, p=p0, tol=tol, max_nodes=BVP_MAX_NODES)
        if sol.status != 0:
            raise RuntimeError(f"solve_bvp: {sol.message}")
        xb = self.breaks(sol.p)

        def evaluate(x):
            x = np.atleast_1d(np.asarray(x, dtype=float))
            out = np.empty((self.n, x.size))
            left = x <= xb[1]
            for j, sel in enumerate((left, ~left)):
                out[:, sel] = sol.sol(self._t(xb, j, x[sel]))[j * self.n:(j + 1) * self.n]
            return out

        return evaluate, sol.p, int(sol.x.size)


def _stress(p):
    """Drive stress from the parameter ``p = log(S/mu_s - 1)`` (keeps ``S > mu_s``, accurate for slow drives)."""
    return MU_S * (1.0 + math.exp(float(p[0])))


def annular_bvp(radius: float, speed: float, tol: float = BVP_TOL, start=None):
    """Annular shear: state ``(g/V, r (g/V)', (v/r) R/V)``; returns ``(S, v(r), start for a neighbour)``."""
    R, V = radius, speed

    def breaks(p):
        return [R, min(R * math.sqrt(_stress(p) / MU_S), 1.999 * R), 2.0 * R]

    def rhs(r, y, p):
        mu = _stress(p) * (R / r) ** 2
        g, q, _ = y
        return np.vstack([q / r, r * inverse_xi_squared(mu) * (g - local_fluidity(mu, 1.0) / V), -R * mu * g / r])

    def left(y, p):
        return np.array([y[0] - local_fluidity(_stress(p), 1.0) / V, y[2] - 1.0])

    def right(y, p):
        return np.array([y[0] - local_fluidity(_stress(p) / 4.0, 1.0) / V, y[2]])

    if start is None:                  # a crude guess: exponential decay over 5 d from S = 0.55
        p0 = math.log(0.55 / MU_S - 1.0)

        def guess(r):
            e = np.exp(-(r - R) / 5.0)
            g = local_fluidity(0.55, 1.0) / V * e
            return np.vstack([g, -r * g / 5.0, e * (2.0 * R - r) / R])
    else:
        guess, p0 = start
    evaluate, p, nodes = _Piecewise(breaks, rhs, left, right, 3).solve(guess, p0, tol)
    return _stress(p), lambda r: evaluate(r)[2] * V * np.asarray(r) / R, ((lambda r: evaluate(r)), p), nodes


def planar_bvp(height: float, weight: float, speed: float, tol: float = BVP_TOL):
    """Planar shear with gravity: state ``(g/V, (g/V)', v/V)``; returns ``(S, v(y), None, nodes)``."""
    H, w, V = height, weight, speed

    def y_yield(p):
        return (_stress(p) / MU_S - 1.0) / w

    inside = lambda p: 0.0 < y_yield(p) < H  # noqa: E731

    def breaks(p):
        return [0.0, min(max(y_yield(p), 1e-3 * H), 0.999 * H), H]

    def rhs(y_, y, p):
        pressure = 1.0 + w * y_
        mu = _stress(p) / pressure
        g, dg, _ = y
        return np.vstack([dg, inverse_xi_squared(mu) * (g - local_fluidity(mu, pressure) / V), -mu * g])

    def left(y, p):
        return np.array([y[0] - local_fluidity(_stress(p), 1.0) / V, y[2] - 1.0])

    def right(y, p):
        pressure = 1.0 + w * H
        return np.array([y[0] - local_fluidity(_stress(p) / pressure, pressure) / V, y[2]])

    p0 = [math.log(0.45 / MU_S - 1.0)]
    if not inside(p0):
        raise RuntimeError("the starting stress puts the yield point outside the layer")

    def guess(y_):
        e = np.exp(-y_ / 5.0)
        g = local_fluidity(0.45, 1.0) / V * e
        return np.vstack([g, -g / 5.0, e * (H - y_) / H])

    evaluate, p, nodes = _Piecewise(breaks, rhs, left, right, 3).solve(guess, p0, tol)
    if not inside(p):
        raise RuntimeError("the yield point left the layer: the split is no longer at mu = mu_s")
    return _stress(p), lambda y_: evaluate(y_)[2] * V, None, nodes


def chute_bvp(width: float, weight: float, tol: float = BVP_TOL):
    """Vertical chute, half width: state ``(g, g', v)``; returns ``(v(0), v(x), state(x), nodes)``."""
    half, w = width / 2.0, weight
    x_y = MU_S / w

    def breaks(p):
        return [0.0, x_y, half]

    def rhs(x, y, p):
        mu = w * x
        g, dg, _ = y
        return np.vstack([dg, inverse_xi_squared(mu) * (g - local_fluidity(mu, 1.0)), -mu * g])

    def left(y, p):
        return np.array([y[1]])

    def right(y, p):
        return np.array([y[0] - local_fluidity(w * half, 1.0), y[2]])

    def guess(x):
        g = local_fluidity(w * half, 1.0) * np.exp((x - half) / 3.0)
        return np.vstack([g, g / 3.0, 0.5 * (1.0 - x / half)])

    evaluate, _, nodes = _Piecewise(breaks, rhs, left, right, 3).solve(guess, None, tol)
    return float(evaluate(0.0)[2, 0]), lambda x: evaluate(x)[2], evaluate, nodes


def independent_values(tol: float = BVP_TOL) -> dict:
    """Every case of :data:`CASES` by the independent solver: ``id -> {"scalars", "velocity", "nodes"}``.

    The slow annular drives are reached by continuation from V = 2.5 (each solve starts from the previous
    one's solution; the scaled state is nearly rate independent, so each start is close)."""
    out, start = {}, None
    for cid, geometry, params, offsets in CASES:
        at = sample_positions(geometry, params, offsets)
        if geometry == "annular":
            use = start if params["radius"] == 50.0 and params["wall_speed"] < 2.5 else None
            s, v, nxt, nodes = annular_bvp(params["radius"], params["wall_speed"], tol, use)
            if params["radius"] == 50.0:
                start = nxt
            scalars = {"mu_wall": s}
        elif geometry == "planar":
            s, v, _, nodes = planar_bvp(params["height"], params["weight"], params["wall_speed"], tol)
            scalars = {"mu_wall": s, "wall_shear_stress": s}    # P = 1 at the moving wall
        else:
            vc, v, _, nodes = chute_bvp(params["width"], params["weight"], tol)
            scalars = {"center_velocity": vc}
        out[cid] = {"scalars": scalars, "velocity": [float(u) for u in v(at)], "nodes": nodes}
    return out


# -------------------------------------------------------------------------------------------------------------
# comparing and writing
# -------------------------------------------------------------------------------------------------------------
def _flat(entry: dict) -> np.ndarray:
    return np.array(list(entry["scalars"].values()) + list(entry["velocity"]), dtype=float)


def relative_difference(a: dict, b: dict) -> float:
    """Largest ``|a/b - 1|`` over the scalars and velocity samples of two entries, and over the excess
    friction ``mu_wall - mu_s`` where there is one (the number that matters for the slow drives)."""
    diff = np.abs(_flat(a) / _flat(b) - 1.0)
    if "mu_wall" in a["scalars"]:
        diff = np.append(diff, abs((a["scalars"]["mu_wall"] - MU_S) / (b["scalars"]["mu_wall"] - MU_S) - 1.0))
    return float(np.max(diff))


def compute() -> dict:
    """ngflow's numbers for every case, cross-checked; raises if any disagrees with the independent solver."""
    import ngflow

    preset = ngflow.MATERIALS["kk2012-disks"]
    if (preset.mu_s, preset.b, preset.A, preset.alpha, preset.xi_form) != (MU_S, B, A, ALPHA, "kk2012"):
        raise RuntimeError("the kk2012-disks preset no longer holds the paper's parameters")
    independent = independent_values(BVP_TOL)
    looser = independent_values(10.0 * BVP_TOL)
    cases, worst, worst_self = [], 0.0, 0.0
    for cid, geometry, params, offsets in CASES:
        mine = ngflow_values(geometry, params, offsets)
        ind = independent[cid]
        diff = relative_difference(mine, ind)
        self_diff = relative_difference(looser[cid], ind)
        worst, worst_self = max(worst, diff), max(worst_self, self_diff)
        if not diff <= CROSS_CHECK_RTOL:
            raise RuntimeError(f"{cid}: ngflow and the independent solve_bvp solution differ by {diff:.2e} "
                               f"(> {CROSS_CHECK_RTOL:g}); nothing written")
        sample_error = np.abs(np.array(mine["velocity"]) / np.array(ind["velocity"]) - 1.0)
        cases.append({
            "id": cid, "geometry": geometry, "parameters": params,
            "scalars": mine["scalars"],
            "velocity_samples": {"x": sample_positions(geometry, params, offsets).tolist(),
                                 "velocity": mine["velocity"],
                                 "rtol": [float(max(RTOL, 2.0 * e)) for e in sample_error]},
            "independent": {"scalars": ind["scalars"], "velocity": ind["velocity"], "nodes": ind["nodes"]},
            "relative_difference": diff,
            "independent_self_difference": self_diff,
        })
    return {
        "description": "Headline numbers of the flows of Kamrin & Koval, PRL 108, 178301 (2012), figs. 2-3, "
                       "from ngflow.solve(case) at the default mesh (material kk2012-disks), with the same "
                       "numbers from an independent scipy.integrate.solve_bvp solution of eq. (5). Velocity "
                       "samples: x is the model coordinate (annular r/d, planar depth y/d, chute x/d from the "
                       "centre line). Checked by tests/test_regression.py.",
        "regenerate": REGENERATE,
        "rtol": RTOL,
        "points": int(ngflow.solvers.DEFAULT_POINTS),
        "material": preset.to_dict(),
        "ngflow_version": ngflow.__version__,
        "cross_check": {
            "method": f"scipy.integrate.solve_bvp, residual tolerance {BVP_TOL:g}, split at mu = mu_s, "
                      "the law and the equations written independently in tests/regenerate_regression.py",
            "required_rtol": CROSS_CHECK_RTOL,
            "max_relative_difference": worst,
            "independent_self_difference": worst_self,
            "independent_self_difference_meaning": f"solve_bvp at tolerance {10 * BVP_TOL:g} against "
                                                   f"{BVP_TOL:g}: the independent solver's own error scale",
        },
        "cases": cases,
    }


def compare(new: dict, stored: dict) -> list[str]:
    """Lines describing every stored number that a fresh computation moved by more than ``RTOL``."""
    old = {c["id"]: c for c in stored["cases"]}
    lines = []
    for case in new["cases"]:
        prev = old.get(case["id"])
        if prev is None:
            lines.append(f"{case['id']}: not in the stored file")
            continue
        for key, value in case["scalars"].items():
            rel = abs(value / prev["scalars"][key] - 1.0)
            if rel > RTOL:
                lines.append(f"{case['id']} {key}: moved by {rel:.2e} (> {RTOL:g})")
        samples = prev["velocity_samples"]
        for x, new_v, old_v, tol in zip(samples["x"], case["velocity_samples"]["velocity"], samples["velocity"],
                                        samples["rtol"]):
            rel = abs(new_v / old_v - 1.0)
            if rel > tol:
                lines.append(f"{case['id']} velocity at x = {x:g}: moved by {rel:.2e} (> {tol:.2g})")
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare with the stored file; write nothing")
    args = parser.parse_args(argv)
    data = compute()
    cc = data["cross_check"]
    print(f"cross-check against solve_bvp: max relative difference {cc['max_relative_difference']:.2e} "
          f"(required <= {CROSS_CHECK_RTOL:g}); solve_bvp's own error scale {cc['independent_self_difference']:.2e}")
    for case in data["cases"]:
        print(f"  {case['id']:<24s} {json.dumps(case['scalars'])}  diff {case['relative_difference']:.1e}")
    if args.check:
        moved = compare(data, json.loads(PATH.read_text()))
        print("\n".join(moved) if moved else f"every stored number reproduced to {RTOL:g}")
        return 1 if moved else 0
    PATH.parent.mkdir(parents=True, exist_ok=True)
    tmp = PATH.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    tmp.replace(PATH)
    print(f"wrote {PATH}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
