"""The steady solver's compiled law: C generated from ngflow.rheology.laws, bit for bit the NumPy law.

The law is written once (Python); ``ngflow.numerics._lawgen`` traces it and prints C. These tests check
that the committed C is what the law generates now (so the two cannot drift apart), that the compiled
loops reproduce the NumPy evaluation exactly — every bit, signed zeros, infinities and NaNs included —
for every preset and every form of xi, and that the tracer refuses what it cannot translate.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import ngflow
from ngflow import rheology as rh
from ngflow.numerics import _kernels, _lawgen
from ngflow.rheology import laws

FORMS = [dict(xi_form="kk2012"), dict(xi_form="hk2013"), dict(xi_form="split", A_below=0.9)]


def _materials():
    for name, mat in ngflow.MATERIALS.items():
        for form in FORMS:
            changes = dict(form)
            if mat.xi_form == "split" and form["xi_form"] != "split":
                changes["A_below"] = None
            yield f"{name}-{form['xi_form']}", dataclasses.replace(mat, **changes)
    # a material with a grain scale, as the laws see it when evaluated directly
    yield "scaled-2d", ngflow.Material(mu_s=0.3, b=0.8, A=0.5, alpha=0.45, d=0.7, mass=2.5)
    yield "scaled-3d", ngflow.Material(mu_s=0.38, b=0.94, A=0.48, alpha=0.5, d=1.3, dimension=3, density=2.6,
                                       xi_form="hk2013")


MATERIALS = dict(_materials())


def _inputs(material, seed=0):
    rng = np.random.default_rng(seed)
    excess = np.concatenate([rng.uniform(-0.3, 0.6, 4000), rng.uniform(-1e-8, 1e-8, 500),
                             [0.0, -0.0, 1e-300, -1e-300, 5e-324, 1e-17, -0.25, np.nan, np.inf, -np.inf]])
    mu = excess + material.mu_s
    mu[:7] = [material.mu_s, 0.0, -0.0, 1e-300, np.nan, np.inf, 2.0]
    pressure = rng.uniform(1e-3, 20.0, excess.size)
    pressure[7:12] = [0.0, np.inf, 1e-300, np.nan, 1e300]
    return mu, pressure, excess


def _same(a, b):
    return (a.shape == b.shape and np.array_equal(a, b, equal_nan=True)
            and np.array_equal(np.signbit(a), np.signbit(b)))


def test_committed_header_is_generated_from_the_law():
    assert _lawgen.HEADER.read_text() == _lawgen.generate(), (
        "src/ngflow/numerics/_law_generated.h is out of date with ngflow/rheology/laws.py: run "
        "`python -m ngflow.numerics._lawgen --write` and reinstall (pip install -e .)")


def test_a_changed_law_changes_the_generated_code(monkeypatch):
    """The drift test above can fail: a different law prints different C."""
    original = laws._local

    def changed(m, p, e, material, ops):
        g, dg = original(m, p, e, material, ops)
        return g * 1.5, dg

    monkeypatch.setattr(laws, "_local", changed)
    assert _lawgen.generate() != _lawgen.HEADER.read_text()


@pytest.mark.parametrize("name", sorted(MATERIALS))
def test_compiled_law_is_the_numpy_law_bit_for_bit(name):
    material = MATERIALS[name]
    mu, pressure, excess = _inputs(material)
    with np.errstate(all="ignore"):
        reference = (rh.nonlocal_coefficients(mu, pressure, material, excess)
                     + rh.local_fluidity_derivatives(mu, pressure, material, excess))
        compiled = (_kernels.CompiledLaw("nonlocal", material)(mu, pressure, excess)
                    + _kernels.CompiledLaw("local", material)(mu, pressure, excess))
    assert len(reference) == len(compiled) == 7
    for ref, got in zip(reference, compiled):
        assert _same(np.asarray(ref, dtype=float), got)


@pytest.mark.parametrize("name", sorted(MATERIALS))
def test_compiled_inertial_number_is_the_numpy_law_bit_for_bit(name):
    """The inertial number of a solution's shear rate, I = gamma_dot t_i(P), compiled from the same law."""
    material = MATERIALS[name]
    _, pressure, excess = _inputs(material, seed=1)
    shear_rate = np.abs(excess) * 3.0
    shear_rate[:4] = [0.0, np.inf, np.nan, 1e-300]
    with np.errstate(all="ignore"):
        reference = rh.inertial_number(shear_rate, pressure, material)
    (got,) = _kernels.CompiledLaw("inertial", material)(shear_rate, pressure)
    assert _same(np.asarray(reference, dtype=float), got)


def test_sub_yield_variant_is_chosen_by_the_material():
    """kk2012 (factor 2**(-2 alpha) below yield) and hk2013 (none) give different 1/xi**2 below yield only."""
    kk = MATERIALS["kk2012-disks-kk2012"]
    hk = dataclasses.replace(kk, xi_form="hk2013")
    e = np.array([-0.1, 0.1])
    mu = e + kk.mu_s
    p = np.ones(2)
    k_kk = _kernels.CompiledLaw("nonlocal", kk)(mu, p, e)[0]
    k_hk = _kernels.CompiledLaw("nonlocal", hk)(mu, p, e)[0]
    assert k_kk[1] == k_hk[1]
    assert k_kk[0] == pytest.approx(k_hk[0] * 2.0 ** (-1.2), rel=1e-15)


def test_compiled_law_refuses_bad_calls():
    material = MATERIALS["kk2012-disks-kk2012"]
    with pytest.raises(ValueError, match="kernel must be one of"):
        _kernels.CompiledLaw("nonsense", material)
    law = _kernels.CompiledLaw("nonlocal", material)
    with pytest.raises(ValueError, match="length"):
        law(np.ones(5), np.ones(4), np.ones(5))


def test_tracer_refuses_what_it_cannot_print():
    graph = _lawgen.Graph()
    x = graph.add("input", (0,), True)
    with pytest.raises(TypeError, match="truth value"):
        bool(x)       # a law that branched on an array value could not be printed as one loop
    with pytest.raises(TypeError, match="cannot be compared"):
        x == 0.0      # nor one that compared one (the default == would quietly compare identities)
    with pytest.raises(TypeError, match="scalar exponent"):
        x ** x
    with pytest.raises(TypeError, match="numbers only"):
        x + "1"
