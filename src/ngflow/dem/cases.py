"""DEM cases: a TOML file with its units written out, validated into a :class:`DemCase`, and its initial packing.

Units
-----
Every number of a case is in the units of the mean grain diameter ``d``, the mass ``m`` of a disk of that
diameter (area density ``4 m / (pi d^2)``) and the force per length ``P`` the pressure-controlled wall
applies (``cell.wall_pressure``, the LAMMPS force per length; 1 by default). Times are in ``sqrt(m/P)``,
velocities in ``d sqrt(P/m)``, gravity as ``m g / (P d)`` (the weight of a grain over the wall force on one
diameter), contact stiffness as ``k_n / P``. These are ngflow's 2D model units (``Material.mass = d = 1``),
so the profiles need no conversion.

In 3D (``dimension = 3``: spheres, the vorticity direction z periodic over ``cell.width``) the units are
``d``, the solid density ``rho_s`` (a sphere of diameter ``d`` has mass ``pi/6 rho_s d^3``) and the wall
pressure ``P`` (a stress): time ``sqrt(rho_s d^2 / P)``, velocity ``sqrt(P / rho_s)``, gravity
``rho_s g d / P``, stiffness ``k_n / (P d)`` -- ngflow's 3D model units (``Material.density = d = 1``).
Every geometry exists in 3D; the 3D annulus is a cylindrical Couette cell periodic along its axis z over
``cell.width`` (:mod:`ngflow.dem.cylindrical`).

Geometries (2D, flow direction periodic, walls of glued grains across the gradient direction)::

    planar_shear     x periodic, fixed bottom wall, top wall moved at wall_speed in x and pushed down
                     with P; no gravity (homogeneous shear: mu uniform)
    planar_gravity   the same with gravity towards the fixed wall (the model's PlanarShear with weight)
    chute            y periodic (vertical), gravity along -y, fixed wall at x = 0, the other wall free in x
                     and pushed with P, held in y (the model's VerticalChute)
    annular          disks between an inner ring of glued grains (surface at r = R = cell.radius, turned at
                     the tangential speed wall_speed at its surface) and an outer ring (surface near 2R)
                     that does not turn but moves radially as one ring under the inward pressure P; no
                     gravity (the model's AnnularShear; cell.length is not used); in 3D spheres between
                     two cylinders of glued spheres, z periodic over cell.width (ngflow.dem.cylindrical)

A case file::

    name = "planar-small"
    geometry = "planar_shear"     # planar_shear | planar_gravity | chute | annular
    dimension = 2                 # 2 (disks) | 3 (spheres)
    seed = 1                      # grain sizes, positions and initial velocities

    [grains]
    count = 200                   # flowing grains
    diameter_range = [0.8, 1.2]   # d uniform in this range, units of the mean diameter (mean must be 1)
    wall_scale = 1.0              # wall grains' diameters over the flowing grains' (the paper: 2 for planar, chute)

    [contact]
    model = "hooke"               # hooke (k_n in P) | hertz (k_n in P / d^(1/2))
    stiffness_ratio = 1e4         # k_n / P
    tangential_ratio = 0.2857     # k_t / k_n
    friction = 0.4                # Coulomb friction of the contacts
    restitution = 0.5             # normal coefficient of restitution (pair_style granular coeff_restitution)

    [cell]
    length = 20.0                 # periodic length, d (planar, chute)
    width = 10.0                  # 3D: periodic length along the vorticity direction z (annular: the axis), d
    radius = 25.0                 # annular: inner wall surface radius R, d (outer wall surface near 2R)
    wall_pressure = 1.0           # P, force per length (sets the unit)
    wall_speed = 0.5              # planar: top wall speed; annular: inner wall surface speed; d sqrt(P/m)
    gravity = 0.0                 # planar_gravity, chute: m g / (P d)

    [run]
    timestep_fraction = 0.02      # dt / binary contact duration of the smallest pair
    chunk_time = 100.0            # sqrt(m/P): one lmp run between steady-state checks
    max_time = 3000.0             # give up waiting for steady state after this time
    sample_interval = 0.5         # time series: one averaged row per interval

    [steady]
    window = 50.0                 # sqrt(m/P): windowed means of the time series
    windows = 3                   # the last this many windows must agree
    tolerance = 3.0               # drift <= tolerance x the block-averaged standard error
    blocks = 5                    # blocks per window for the standard error

    [average]
    time = 500.0                  # sqrt(m/P): dumped after steady state for the profiles
    dump_interval = 2.0           # sqrt(m/P) between dumped frames
    blocks = 5                    # block averages for the standard errors
    bin_width = 1.0               # d, bins across the flow
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError, check_choice, check_int, check_real

__all__ = ["DemCase", "GEOMETRIES", "load_case", "case_from_dict", "Packing", "timestep", "case_to_toml"]

#: The geometries a case may take, with one line each.
GEOMETRIES = {
    "planar_shear": "planar shear between rough walls, pressure-controlled top wall, no gravity",
    "planar_gravity": "planar shear with gravity towards the fixed wall",
    "chute": "vertical chute between rough walls, gravity along the walls, one wall pressure-controlled",
    "annular": "annular shear R <= r <= 2R, inner rough wall turned, outer rough wall under pressure, no gravity",
}
CONTACT_MODELS = ("hooke", "hertz")
#: Area density of the disks: a disk of the mean diameter d = 1 has mass m = 1.
DISK_DENSITY = 4.0 / math.pi
#: Grain types in the LAMMPS data file. In the annulus the driven (turned) inner ring is MOVING_WALL and the
#: outer ring, which does not turn but carries the pressure, FIXED_WALL.
FLOW, FIXED_WALL, MOVING_WALL = 1, 2, 3

_SECTIONS = {
    "grains": {"count": 200, "diameter_range": [0.8, 1.2], "wall_scale": 1.0},
    "contact": {"model": "hooke", "stiffness_ratio": 1.0e4, "tangential_ratio": 2.0 / 7.0, "friction": 0.4,
                "restitution": 0.5},
    "cell": {"length": 20.0, "width": 10.0, "radius": 25.0, "wall_pressure": 1.0, "wall_speed": 0.5, "gravity": 0.0},
    "run": {"timestep_fraction": 0.02, "chunk_time": 100.0, "max_time": 3000.0, "sample_interval": 0.5},
    "steady": {"window": 50.0, "windows": 3, "tolerance": 3.0, "blocks": 5},
    "average": {"time": 500.0, "dump_interval": 2.0, "blocks": 5, "bin_width": 1.0},
}
_UNITS = {
    "grains.count": "grains", "grains.diameter_range": "d", "grains.wall_scale": "1 (wall d / flowing d)",
    "contact.stiffness_ratio": "k_n / P (hooke) or k_n d^(1/2) / P (hertz)", "contact.tangential_ratio": "k_t / k_n",
    "contact.friction": "1", "contact.restitution": "1",
    "cell.length": "d", "cell.width": "d", "cell.radius": "d", "cell.wall_pressure": "force / length (the LAMMPS unit)",
    "cell.wall_speed": "d sqrt(P/m)", "cell.gravity": "m g / (P d)",
    "run.timestep_fraction": "dt / contact duration", "run.chunk_time": "sqrt(m/P)", "run.max_time": "sqrt(m/P)",
    "run.sample_interval": "sqrt(m/P)", "steady.window": "sqrt(m/P)", "steady.windows": "windows",
    "steady.tolerance": "standard errors", "steady.blocks": "blocks", "average.time": "sqrt(m/P)",
    "average.dump_interval": "sqrt(m/P)", "average.blocks": "blocks", "average.bin_width": "d",
}

#: The keys whose unit differs in 3D (d, rho_s, P a stress).
_UNITS_3D = {
    "contact.stiffness_ratio": "k_n / (P d) (hooke) or k_n d^(1/2) / (P d) (hertz)",
    "cell.wall_pressure": "stress (the LAMMPS unit)", "cell.wall_speed": "sqrt(P/rho_s)",
    "cell.gravity": "rho_s g d / P", "run.chunk_time": "sqrt(rho_s d^2/P)", "run.max_time": "sqrt(rho_s d^2/P)",
    "run.sample_interval": "sqrt(rho_s d^2/P)", "steady.window": "sqrt(rho_s d^2/P)",
    "average.time": "sqrt(rho_s d^2/P)", "average.dump_interval": "sqrt(rho_s d^2/P)",
}


@dataclass(frozen=True)
class DemCase:
    """One 2D DEM case; every field in the units of the module docstring (``d``, ``m``, ``P``).

    Parameters
    ----------
    name : str
        Label of the case and of its datasets.
    geometry : {"planar_shear", "planar_gravity", "chute", "annular"}
        The flow (see :data:`GEOMETRIES`).
    dimension : {2, 3}
        Disks (2) or spheres (3); the units of the module docstring.
    seed : int
        Seed of the grain sizes, the initial positions and velocities, in [0, 2**31 - 1].
    grains : int
        Number of flowing grains, in [10, 10**7].
    diameter_range : (float, float)
        Grain diameters uniform in ``[low, high]`` [d], with ``(low + high) / 2 = 1`` and ``0 < low <= high``.
    wall_scale : float
        Diameters of the wall grains over those of the flowing grains (same spread), in [0.5, 5]; the paper's
        planar and chute runs used 2 (rougher walls).
    contact_model : {"hooke", "hertz"}
        Normal contact law of ``pair_style granular``.
    stiffness_ratio : float
        Normal stiffness ``k_n / P`` (hooke), ``k_n d^(1/2) / P`` (hertz), in [10, 1e9].
    tangential_ratio : float
        ``k_t / k_n`` of ``tangential linear_history``, in (0, 10].
    friction : float
        Contact friction coefficient, in [0, 10].
    restitution : float
        Normal coefficient of restitution, in (0, 1].
    length : float
        Periodic length of the cell [d], in [4, 1e5] (at least 4 wall grains); not used by ``annular``.
    width : float
        3D: periodic length along the vorticity direction z [d], in [3, 1e4] (``annular``: along the cylinders'
        axis); not used in 2D.
    radius : float
        ``annular``: radius R of the inner wall's surface [d], in [4, 1e4]; the outer wall's surface is built
        at 2R and then moves radially under the pressure. Not used by the other geometries.
    wall_pressure : float
        Force per length on the pressure-controlled wall (the LAMMPS force unit), > 0.
    wall_speed : float
        Planar geometries: speed of the top wall; ``annular``: tangential speed of the inner wall at its
        surface, ``V = R Omega`` [d sqrt(P/m)], in [0, 1e3]; 0 for the chute.
    gravity : float
        ``m g / (P d)``, in [0, 10]; 0 for ``planar_shear`` and ``annular``, > 0 for the others.
    timestep_fraction, chunk_time, max_time, sample_interval
        Run controls: ``dt`` over the contact duration of the lightest pair (in (0, 0.2]), the time of one
        ``lmp`` run between steady-state checks, the time after which to stop waiting, and the averaging
        interval of the time series [sqrt(m/P)].
    steady_window, steady_windows, steady_tolerance, steady_blocks
        Steady-state test (:func:`ngflow.dem.run.detect_steady`).
    average_time, dump_interval, average_blocks, bin_width
        Profile averaging: the time dumped after steady state, the time between frames, the number of blocks
        of the standard errors and the bin width across the flow [d].
    """

    name: str
    geometry: str
    dimension: int = 2
    seed: int = 1
    grains: int = 200
    diameter_range: tuple = (0.8, 1.2)
    wall_scale: float = 1.0
    contact_model: str = "hooke"
    stiffness_ratio: float = 1.0e4
    tangential_ratio: float = 2.0 / 7.0
    friction: float = 0.4
    restitution: float = 0.5
    length: float = 20.0
    width: float = 10.0
    radius: float = 25.0
    wall_pressure: float = 1.0
    wall_speed: float = 0.5
    gravity: float = 0.0
    timestep_fraction: float = 0.02
    chunk_time: float = 100.0
    max_time: float = 3000.0
    sample_interval: float = 0.5
    steady_window: float = 50.0
    steady_windows: int = 3
    steady_tolerance: float = 3.0
    steady_blocks: int = 5
    average_time: float = 500.0
    dump_interval: float = 2.0
    average_blocks: int = 5
    bin_width: float = 1.0
    source: str = field(default="", compare=False)

    def __post_init__(self):
        def set_(k, v):
            object.__setattr__(self, k, v)

        w = self._where
        if not isinstance(self.name, str) or not self.name.strip():
            raise InputError(f"{w('name')} must be a non-empty string, got {self.name!r}")
        check_choice(w("geometry"), self.geometry, tuple(GEOMETRIES))
        set_("dimension", check_int(w("dimension"), self.dimension, low=2, high=3))
        set_("seed", check_int(w("seed"), self.seed, low=0, high=2**31 - 1))
        set_("grains", check_int(w("grains.count"), self.grains, low=10, high=10**7))
        rng = self.diameter_range
        if not isinstance(rng, (list, tuple)) or len(rng) != 2:
            raise InputError(f"{w('grains.diameter_range')} must be [low, high] in d, got {rng!r}")
        lo = check_real(w("grains.diameter_range[0]"), rng[0], low=0.0)
        hi = check_real(w("grains.diameter_range[1]"), rng[1], low=lo, low_open=False, high=10.0)
        if abs(0.5 * (lo + hi) - 1.0) > 1e-9:
            raise InputError(f"{w('grains.diameter_range')} must have mean 1 (the unit d is the mean diameter), "
                             f"got [{lo:g}, {hi:g}]")
        set_("diameter_range", (lo, hi))
        check_choice(w("contact.model"), self.contact_model, CONTACT_MODELS)
        for key, name, low, high, lo_open in (
                ("stiffness_ratio", "contact.stiffness_ratio", 10.0, 1e9, False),
                ("tangential_ratio", "contact.tangential_ratio", 0.0, 10.0, True),
                ("friction", "contact.friction", 0.0, 10.0, False),
                ("restitution", "contact.restitution", 0.0, 1.0, True),
                ("wall_scale", "grains.wall_scale", 0.5, 5.0, False),
                ("length", "cell.length", 4.0, 1e5, False),
                ("radius", "cell.radius", 4.0, 1e4, False),
                ("width", "cell.width", 3.0, 1e4, False),
                ("wall_pressure", "cell.wall_pressure", 0.0, 1e12, True),
                ("wall_speed", "cell.wall_speed", 0.0, 1e3, False),
                ("gravity", "cell.gravity", 0.0, 10.0, False),
                ("timestep_fraction", "run.timestep_fraction", 0.0, 0.2, True),
                ("chunk_time", "run.chunk_time", 0.0, 1e9, True),
                ("max_time", "run.max_time", 0.0, 1e9, True),
                ("sample_interval", "run.sample_interval", 0.0, 1e6, True),
                ("steady_window", "steady.window", 0.0, 1e9, True),
                ("steady_tolerance", "steady.tolerance", 0.0, 100.0, True),
                ("average_time", "average.time", 0.0, 1e9, True),
                ("dump_interval", "average.dump_interval", 0.0, 1e9, True),
                ("bin_width", "average.bin_width", 0.05, 1e4, False)):
            set_(key, check_real(w(name), getattr(self, key), low=low, high=high, low_open=lo_open,
                                 high_open=False))
        set_("steady_windows", check_int(w("steady.windows"), self.steady_windows, low=2, high=100))
        set_("steady_blocks", check_int(w("steady.blocks"), self.steady_blocks, low=2, high=1000))
        set_("average_blocks", check_int(w("average.blocks"), self.average_blocks, low=2, high=1000))
        if self.geometry == "planar_shear" and self.gravity != 0.0:
            raise InputError(f"{w('cell.gravity')} must be 0 for planar_shear (use planar_gravity), "
                             f"got {self.gravity:g}")
        if self.geometry == "annular" and self.gravity != 0.0:
            raise InputError(f"{w('cell.gravity')} must be 0 for annular (no gravity in the plane), "
                             f"got {self.gravity:g}")
        if self.geometry in ("planar_gravity", "chute") and self.gravity == 0.0:
            raise InputError(f"{w('cell.gravity')} must be > 0 for {self.geometry}")
        if self.geometry == "chute" and self.wall_speed != 0.0:
            raise InputError(f"{w('cell.wall_speed')} must be 0 for the chute (gravity drives it), "
                             f"got {self.wall_speed:g}")
        if self.sample_interval > self.chunk_time:
            raise InputError(f"{w('run.sample_interval')} ({self.sample_interval:g}) must not exceed "
                             f"run.chunk_time ({self.chunk_time:g})")
        if self.dump_interval > self.average_time:
            raise InputError(f"{w('average.dump_interval')} ({self.dump_interval:g}) must not exceed "
                             f"average.time ({self.average_time:g})")
        frames = int(self.average_time / self.dump_interval + 1e-9)
        if frames < self.average_blocks:
            raise InputError(f"{w('average.blocks')} ({self.average_blocks}) must not exceed the number of "
                             f"dumped frames, average.time / average.dump_interval = {frames}")

    def _where(self, key: str) -> str:
        return f"{self.source}: {key}" if self.source else key

    # ---- derived facts ------------------------------------------------------------------------------
    @property
    def flow_axis(self) -> int:
        """Index (0 = x, 1 = y) of the periodic flow direction."""
        return 1 if self.geometry == "chute" else 0

    @property
    def gradient_axis(self) -> int:
        """Index of the direction across the flow (walls at its two ends)."""
        return 1 - self.flow_axis

    @property
    def timestep(self) -> float:
        """``dt`` [sqrt(m/P)] (see :func:`timestep`)."""
        return timestep(self)

    def steps(self, time: float) -> int:
        """Number of time steps in ``time`` [sqrt(m/P)] (at least 1)."""
        return max(1, int(round(time / self.timestep)))

    def units(self) -> dict:
        """Each case key -> its unit, as written to ``case.toml`` and to the provenance."""
        return dict(_UNITS) if self.dimension == 2 else {**_UNITS, **_UNITS_3D}


def timestep(case: DemCase) -> float:
    """Time step ``dt = timestep_fraction * t_c`` with ``t_c = pi sqrt(m_eff / k_n)`` the undamped contact
    duration of the lightest pair (two grains of the smallest diameter, ``m_eff = m_min / 2``; a disk's mass
    ``d^2``, a sphere's ``pi/6 d^3``).

    For the Hertz law the stiffness is taken at an overlap of 1 % of ``d_min`` (``k_n sqrt(delta)``), about the
    overlap at ``k_n / P = 1e4``; in the units of the case ``P = cell.wall_pressure``.
    """
    d_min = case.diameter_range[0]
    # a disk's mass is d^2 (m = 1 at d = 1), a sphere's pi/6 d^3 (rho_s = 1)
    m_eff = 0.5 * (d_min ** 2 if case.dimension == 2 else math.pi / 6.0 * d_min ** 3)
    k = case.stiffness_ratio * case.wall_pressure
    if case.contact_model == "hertz":
        k *= math.sqrt(0.01 * d_min)
    # time is in sqrt(m/P): with P != 1 the LAMMPS time unit is sqrt(m/(force/length)) = sqrt(1/P) of ours
    return case.timestep_fraction * math.pi * math.sqrt(m_eff / k) * math.sqrt(case.wall_pressure)


def load_case(path) -> DemCase:
    """Read a case file (TOML, keys of the module docstring); unknown keys and bad values raise
    :class:`InputError` naming the key and the file."""
    from ..io.toml import load_toml

    path = os.fspath(path)
    return case_from_dict(load_toml(path, "DEM case"), source=path)


def case_from_dict(spec: dict, source: str = "") -> DemCase:
    """Build a :class:`DemCase` from the parsed TOML tables (defaults filled in from :data:`_SECTIONS`)."""
    from ..io.toml import check_keys, table

    where = f"{source}: " if source else ""
    try:
        check_keys(spec, ("name", "geometry", "dimension", "seed", *_SECTIONS), "DEM case")
        for section, defaults in _SECTIONS.items():
            check_keys(table(spec, section), tuple(defaults), section)
    except InputError as exc:
        raise InputError(f"{where}{exc}") from None
    if "geometry" not in spec:
        raise InputError(f"{where}geometry is required: one of {', '.join(repr(g) for g in GEOMETRIES)}")
    g = {s: {**d, **spec.get(s, {})} for s, d in _SECTIONS.items()}
    name = spec.get("name", os.path.splitext(os.path.basename(source))[0] if source else "dem")
    geometry = spec["geometry"]
    speed_default = 0.0 if geometry == "chute" else 0.5
    return DemCase(
        name=name, geometry=geometry, dimension=spec.get("dimension", 2), seed=spec.get("seed", 1),
        grains=g["grains"]["count"],
        diameter_range=g["grains"]["diameter_range"], wall_scale=g["grains"]["wall_scale"],
        contact_model=g["contact"]["model"],
        stiffness_ratio=g["contact"]["stiffness_ratio"], tangential_ratio=g["contact"]["tangential_ratio"],
        friction=g["contact"]["friction"], restitution=g["contact"]["restitution"], length=g["cell"]["length"],
        radius=g["cell"]["radius"], width=g["cell"]["width"],
        wall_pressure=g["cell"]["wall_pressure"],
        wall_speed=spec.get("cell", {}).get("wall_speed", speed_default), gravity=g["cell"]["gravity"],
        timestep_fraction=g["run"]["timestep_fraction"], chunk_time=g["run"]["chunk_time"],
        max_time=g["run"]["max_time"], sample_interval=g["run"]["sample_interval"],
        steady_window=g["steady"]["window"], steady_windows=g["steady"]["windows"],
        steady_tolerance=g["steady"]["tolerance"], steady_blocks=g["steady"]["blocks"],
        average_time=g["average"]["time"], dump_interval=g["average"]["dump_interval"],
        average_blocks=g["average"]["blocks"], bin_width=g["average"]["bin_width"], source=source)


def case_to_toml(case: DemCase) -> str:
    """The case as a TOML file that :func:`load_case` reads back to an equal case, with a ``[units]`` table."""
    from ..io.toml import dump_toml

    data = {
        "name": case.name, "geometry": case.geometry, "dimension": case.dimension, "seed": case.seed,
        "grains": {"count": case.grains, "diameter_range": list(case.diameter_range),
                   "wall_scale": case.wall_scale},
        "contact": {"model": case.contact_model, "stiffness_ratio": case.stiffness_ratio,
                    "tangential_ratio": case.tangential_ratio, "friction": case.friction,
                    "restitution": case.restitution},
        "cell": {"length": case.length, "width": case.width, "radius": case.radius,
                 "wall_pressure": case.wall_pressure, "wall_speed": case.wall_speed,
                 "gravity": case.gravity},
        "run": {"timestep_fraction": case.timestep_fraction, "chunk_time": case.chunk_time,
                "max_time": case.max_time, "sample_interval": case.sample_interval},
        "steady": {"window": case.steady_window, "windows": case.steady_windows,
                   "tolerance": case.steady_tolerance, "blocks": case.steady_blocks},
        "average": {"time": case.average_time, "dump_interval": case.dump_interval,
                    "blocks": case.average_blocks, "bin_width": case.bin_width},
    }
    units = "\n".join(f"#   {k}: {v}" for k, v in case.units().items())
    scale = ("m = mass of a disk of diameter d,\n# P = cell.wall_pressure; time sqrt(m/P), velocity d sqrt(P/m)"
             if case.dimension == 2 else "rho_s = solid density,\n# P = cell.wall_pressure (a stress); time "
             "sqrt(rho_s d^2/P), velocity sqrt(P/rho_s)")
    return (f"# DEM case {case.name} (ngflow.dem). Units: d = mean grain diameter, {scale}.\n{units}\n"
            + dump_toml(data))


# ---------------------------------------------------------------------------------------------------------
# the initial packing
# ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Packing:
    """Grains of the initial state, in (flow, gradient) coordinates and then in LAMMPS (x, y).

    Attributes
    ----------
    position : ndarray, shape (n, dimension)
        Centres (x, y[, z]) [d].
    diameter : ndarray, shape (n,)
        Diameters [d].
    kind : ndarray of int, shape (n,)
        :data:`FLOW`, :data:`FIXED_WALL` or :data:`MOVING_WALL`.
    velocity : ndarray, shape (n, dimension)
        Initial velocities [d sqrt(P/m)] (small random ones for the flowing grains, the wall speed for the
        moving wall).
    box : ndarray, shape (dimension, 2)
        ``[[xlo, xhi], [ylo, yhi][, [zlo, zhi]]]`` of the LAMMPS box.
    wall_positions : (float, float)
        Gradient coordinate of the fixed wall's and the moving wall's grain centres.
    """

    position: np.ndarray
    diameter: np.ndarray
    kind: np.ndarray
    velocity: np.ndarray
    box: np.ndarray
    wall_positions: tuple


def replace(case: DemCase, **changes) -> DemCase:
    """``dataclasses.replace`` for a case (validated again)."""
    return dataclasses.replace(case, **changes)
