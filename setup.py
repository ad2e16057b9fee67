"""Build of ngflow's compiled kernels; everything else about the package is in pyproject.toml.

The kernels (``ngflow.numerics._ckernels``) are plain C on the CPython API and the buffer protocol, compiled
here once at ``pip install`` time, so that no process pays a JIT's import, cache-load or compile cost.
"""

import sys

from setuptools import Extension, setup

# Contracting a*b + c into one FMA changes rounding where the target has FMA (aarch64, or x86 built with
# -march): keep IEEE operation-by-operation results, the same on every machine.
_ARGS = [] if sys.platform == "win32" else ["-ffp-contract=off"]

setup(
    ext_modules=[
        Extension(
            "ngflow.numerics._ckernels",
            sources=["src/ngflow/numerics/_ckernels.c"],
            extra_compile_args=_ARGS,
        )
    ]
)
