"""Build the Cython kernels: every ``mesher_core/**/_*_cy.pyx`` becomes an extension module."""

from pathlib import Path

import numpy
from Cython.Build import cythonize
from setuptools import Extension, setup

ROOT = Path(__file__).parent


def _extensions() -> list[Extension]:
    modules = []
    for pyx in sorted(ROOT.glob("mesher_core/**/_*_cy.pyx")):
        rel = pyx.relative_to(ROOT).with_suffix("")
        modules.append(Extension(
            ".".join(rel.parts),
            [str(pyx.relative_to(ROOT))],
            include_dirs=[numpy.get_include()],
            define_macros=[("NPY_NO_DEPRECATED_API", "NPY_1_7_API_VERSION")],
            # Exact predicates rely on strict IEEE double rounding: no -ffast-math, no x87,
            # and no contraction of a*b+c into an FMA that would change rounding.
            extra_compile_args=["-O3", "-ffp-contract=off", "-fno-fast-math"],
        ))
    return modules


setup(ext_modules=cythonize(
    _extensions(),
    language_level=3,
    compiler_directives={
        "boundscheck": False,
        "wraparound": False,
        "cdivision": True,
        "initializedcheck": False,
        "embedsignature": True,
    },
))
