"""A granular material for the nonlocal fluidity model (a frozen dataclass) and the published presets."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

from ..errors import InputError, check_choice, check_real

__all__ = ["Material", "MATERIALS", "get_material", "XiForm", "ModelForm"]

XiForm = Literal["kk2012", "hk2013", "split"]
#: ``"kk2012"``: the paper's steady law relaxing in time; ``"dynamic"``: Henann & Kamrin (2014) (see
#: :mod:`ngflow.rheology.dynamic`).
ModelForm = Literal["kk2012", "dynamic"]

#: Fields of the time-dependent extension (issue 10) and their defaults; :meth:`Material.to_dict` leaves them
#: out at these values, so steady outputs of existing materials are unchanged.
_DYNAMIC_DEFAULTS = {"t0": 1.0, "model": "kk2012"}
#: Fields of the cooperativity forms (issue 11) left out of :meth:`Material.to_dict` at these values likewise.
_FORM_DEFAULTS = {"A_below": None}


@dataclass(frozen=True)
class Material:
    """Parameters of a granular material for the nonlocal fluidity model (immutable).

    Parameters
    ----------
    mu_s : float
        Static yield friction coefficient, > 0 [-].
    b : float
        Slope of the local law ``mu = mu_s + b I``, > 0 [-].
    A : float
        Nonlocal amplitude of the cooperativity length, > 0 [-].
    alpha : float
        Exponent of the cooperativity length, > 0 [-].
    d : float
        Grain diameter [length]; 1 in the dimensionless units of the flow cases.
    dimension : {2, 3}
        2 for disks (uses ``mass``), 3 for spheres (uses ``density``).
    mass : float, optional
        Grain mass [mass], 2D only; defaults to 1.
    density : float, optional
        Solid density [mass / length**3], 3D only; defaults to 1.

        ``d``, ``mass`` and ``density`` are the grain scale of the laws evaluated directly (``inertial_time``).
        The flow cases and fits work in model units *per mean grain*: lengths in the mean diameter, velocities
        in ``d sqrt(P_wall/m)`` (2D, ``m`` the mean disk mass) or ``sqrt(P_wall/rho_s)`` (3D), so they solve
        with :meth:`dimensionless` (``d = m = rho_s = 1``) and a polydisperse sample's scale is given with its
        data (a dataset's ``[units]``); :func:`ngflow.analysis.calibration.fit` refuses other values.
    xi_form : {"kk2012", "hk2013", "split"}
        ``"kk2012"``: ``xi = A d ((1 + H(mu_s - mu)) / |mu - mu_s|)**alpha`` (eq. 4 of the paper, a
        factor 2 below yield); ``"hk2013"``: ``xi = A d / |mu - mu_s|**alpha`` (no factor, Henann & Kamrin 2013);
        ``"split"``: ``xi = A d / |mu - mu_s|**alpha`` above yield and ``A_below d / |mu - mu_s|**alpha`` below
        (separate amplitudes for the flowing and the creeping material).
    name : str
        A label; the preset's key for presets.
    t0 : float
        Fluidity relaxation time, > 0, in the inertial-time units of the flow (default 1): the factor of
        ``dg/dt`` in either model form.
    model : {"kk2012", "dynamic"}
        Which fluidity equation the material obeys (see :mod:`ngflow.rheology.dynamic`):
        ``"kk2012"`` (default), the paper's law relaxing, ``t0 dg/dt = xi**2 lap g - (g - g_loc)``, whose
        steady state is eq. (5); ``"dynamic"``, Henann & Kamrin (2014),
        ``t0 dg/dt = A**2 d**2 lap g - (mu_s - mu) g - b t_i(P) mu g**2``, for which ``g = 0`` is always a
        solution and flow needs a size-dependent threshold (``alpha`` and ``xi_form`` play no part in it:
        its cooperativity length is ``A d / sqrt|mu - mu_s|``).
    A_below : float, optional
        The amplitude below yield of the ``"split"`` form, > 0 [-] (required by it, refused by the others).
    """

    mu_s: float
    b: float
    A: float
    alpha: float
    d: float = 1.0
    dimension: int = 2
    mass: float | None = None
    density: float | None = None
    xi_form: XiForm = "kk2012"
    name: str = ""
    t0: float = 1.0
    model: ModelForm = "kk2012"
    A_below: float | None = None

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "mu_s", check_real("mu_s", self.mu_s, low=0.0))
        set_(self, "b", check_real("b", self.b, low=0.0))
        set_(self, "A", check_real("A", self.A, low=0.0))
        set_(self, "alpha", check_real("alpha", self.alpha, low=0.0))
        set_(self, "d", check_real("d", self.d, low=0.0))
        check_choice("dimension", self.dimension, (2, 3))
        check_choice("xi_form", self.xi_form, ("kk2012", "hk2013", "split"))
        if self.xi_form == "split":
            if self.A_below is None:
                raise InputError('xi_form = "split" needs A_below, the amplitude of xi below yield (> 0)')
            set_(self, "A_below", check_real("A_below", self.A_below, low=0.0))
        elif self.A_below is not None:
            raise InputError(f'A_below applies to xi_form = "split" only; this material has xi_form = '
                             f'{self.xi_form!r}')
        set_(self, "t0", check_real("t0", self.t0, low=0.0))
        check_choice("model", self.model, ("kk2012", "dynamic"))
        if self.dimension == 2:
            if self.density is not None:
                raise InputError("density applies to 3D materials only (dimension=3); give mass for 2D disks")
            set_(self, "mass", 1.0 if self.mass is None else check_real("mass", self.mass, low=0.0))
        else:
            if self.mass is not None:
                raise InputError("mass applies to 2D materials only (dimension=2); give density for 3D spheres")
            set_(self, "density", 1.0 if self.density is None else check_real("density", self.density, low=0.0))

    @property
    def subyield_factor(self) -> float:
        """The factor ``c`` multiplying ``1/|mu - mu_s|`` in xi below yield (2 for kk2012, 1 for hk2013)."""
        return 2.0 if self.xi_form == "kk2012" else 1.0

    @property
    def subyield_scale(self) -> float:
        """The factor of ``1/xi**2`` below yield relative to ``|mu - mu_s|**(2 alpha) / (A d)**2``:
        ``2**(-2 alpha)`` (kk2012), 1 (hk2013), ``(A / A_below)**2`` (split)."""
        if self.xi_form == "split":
            return (self.A / self.A_below) ** 2
        return self.subyield_factor ** (-2.0 * self.alpha)

    def dimensionless(self) -> "Material":
        """The same material in units of grain size, wall pressure and inertial time (d = m = rho_s = 1)."""
        if self.d == 1.0 and (self.mass if self.dimension == 2 else self.density) == 1.0:
            return self
        if self.dimension == 2:
            return dataclasses.replace(self, d=1.0, mass=1.0)
        return dataclasses.replace(self, d=1.0, density=1.0)

    def to_dict(self) -> dict:
        """Plain-data view, for JSON (``t0`` and ``model`` only where they differ from their defaults, so that
        ``Material(**m.to_dict()) == m`` and the records of steady kk2012 materials stay as they were)."""
        out = dataclasses.asdict(self)
        for key, default in {**_DYNAMIC_DEFAULTS, **_FORM_DEFAULTS}.items():
            if out[key] == default:
                del out[key]
        return out


#: Published parameter sets, by name.
MATERIALS: dict[str, Material] = {
    "kk2012-disks": Material(mu_s=0.26, b=1.05, A=0.31, alpha=0.6, dimension=2, xi_form="kk2012",
                             name="kk2012-disks"),
    "hk2013-glass-beads": Material(mu_s=0.3819, b=0.9377, A=0.48, alpha=0.5, dimension=3, xi_form="hk2013",
                                   name="hk2013-glass-beads"),
    # the same beads in the dynamic form (Henann & Kamrin 2014; inclines: Kamrin & Henann 2015)
    "glass-beads-dynamic": Material(mu_s=0.3819, b=0.9377, A=0.48, alpha=0.5, dimension=3, xi_form="hk2013",
                                   model="dynamic", name="glass-beads-dynamic"),
}


def get_material(material: "str | Material") -> Material:
    """Return a :class:`Material` from a preset name or a material object."""
    if isinstance(material, Material):
        return material
    if isinstance(material, str) and material in MATERIALS:
        return MATERIALS[material]
    names = ", ".join(sorted(MATERIALS))
    raise InputError(f"material must be a Material or one of the presets {names}; got {material!r}")
