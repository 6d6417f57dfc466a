"""The compiled part of redundpost: one C shared library built at install time (issue 15).

Every ``redundpost/native/*.c`` file goes into one library, ``redundpost/_native*.so``, that
:mod:`redundpost.native` loads with ctypes (no Python headers and no numpy headers needed to
build it: only a C compiler). The flags keep the arithmetic IEEE-exact and the same on every
x86-64 and arm64 machine: no fast-math, no FMA contraction, no ``-march=native`` (a library built
on one machine gives the same bits on another, so golden files hold everywhere).
"""

from glob import glob

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "redundpost._native",
            sources=sorted(glob("redundpost/native/*.c")),
            depends=sorted(glob("redundpost/native/*.h")),
            extra_compile_args=["-O2", "-std=c99", "-ffp-contract=off", "-fno-math-errno",
                                "-Wall", "-Wextra", "-Wno-unused-parameter"],
            libraries=["m"],
        )
    ]
)
