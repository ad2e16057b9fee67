"""Build of ngflow's compiled kernels; everything else about the package is in pyproject.toml.

The kernels (``ngflow.numerics._ckernels``) are plain C on the CPython API and the buffer protocol, compiled
here once at ``pip install`` time, so that no process pays a JIT's import, cache-load or compile cost.
"""

import sys

from setuptools import Extension, setup

# Contracting a*b + c into one FMA changes rounding where the target has FMA (aarch64, or x86 built with
# -march): keep IEEE operation-by-operation results, the same on every machine.
# -fno-math-errno lets sqrt be vectorised (it only stops setting errno, which nothing reads; results unchanged).
# -fno-trapping-math lets loops with comparisons and selects (the law's H(mu - mu_s), NumPy's maximum) be
# vectorised: it only allows floating-point exception flags to differ, which nothing reads (NumPy clears
# them before its own loops); every operation still rounds as written.
_ARGS = [] if sys.platform == "win32" else ["-ffp-contract=off", "-fno-math-errno", "-fno-trapping-math"]

setup(
    ext_modules=[
        Extension(
            "ngflow.numerics._ckernels",
            sources=["src/ngflow/numerics/_ckernels.c"],
            # the material law's loops, generated from ngflow/rheology/laws.py by ngflow.numerics._lawgen
            depends=["src/ngflow/numerics/_law_generated.h", "src/ngflow/numerics/_mesh.h"],
            extra_compile_args=_ARGS,
        )
    ]
)
