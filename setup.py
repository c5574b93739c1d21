"""Build the Cython layers of prunefc.

Every ``*.pyx`` under ``cext/``, ``sim_bridge/``, ``prunefc/`` and ``firmware_py/`` is compiled; each one names
its own C sources with a ``# distutils: sources = ...`` header, so adding a
module never needs an edit here.  The C is compiled with ``-ffp-contract=off``
so that the host build and the Cortex-M4F build round identically (see
docs/timing.md) and with ``-std=c99`` because the kernels are MCU C.
"""
import os
from glob import glob

import numpy
from Cython.Build import cythonize
from setuptools import Extension, setup

C_FLAGS = ["-std=c99", "-O2", "-ffp-contract=off", "-fno-math-errno", "-Wall",
           "-Wno-unused-function", "-Wno-unreachable-code"]

extensions = [
    Extension(
        path[:-4].replace("/", "."),
        [path],
        include_dirs=[numpy.get_include(), "cext/include"],
        extra_compile_args=C_FLAGS,
        define_macros=[("NPY_NO_DEPRECATED_API", "NPY_1_7_API_VERSION")],
    )
    for path in sorted(glob("cext/*.pyx") + glob("sim_bridge/*.pyx") + glob("prunefc/*.pyx")
                       + glob("firmware_py/*.pyx"))
    # PRUNEFC_BUILD_ONLY=cext builds only matching modules (developers rebuilding one part)
    if os.environ.get("PRUNEFC_BUILD_ONLY", "") in path
]

setup(
    ext_modules=cythonize(
        extensions,
        language_level=3,
        compiler_directives={"boundscheck": False, "wraparound": False, "cdivision": True,
                             "initializedcheck": False},
    )
)
