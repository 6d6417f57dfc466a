"""The compiled part of redundpost: one C shared library built at install time.

Every ``redundpost/native/*.c`` file goes into one library, ``redundpost/_native*.so`` (``.pyd``
on Windows), that :mod:`redundpost.native` loads with ctypes: no Python headers and no numpy
headers are needed to build it, only a C compiler. The flags keep the arithmetic IEEE-exact and the
same on every machine: no fast-math, no FMA contraction, no ``-march=native`` (a library built on
one machine gives the same bits on another, so golden files hold everywhere).

Per compiler: GCC and clang (Linux, macOS) get ``-std=c99 -ffp-contract=off -fno-math-errno``;
MSVC gets ``/std:c11 /fp:precise`` (no contraction under /fp:precise from Visual Studio 2022 on;
``/fp:contract`` would allow it) and no libm. The kernels are ISO C (rp.h's macros; no
variable-length arrays), which tests/unit/core/test_native.py checks with ``-DRP_ISO_C -pedantic-errors``.
The library is not a Python module: it exports no ``PyInit`` function, so none is asked for.
"""

from glob import glob

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

FLAGS = {
    "unix": ["-O2", "-std=c99", "-ffp-contract=off", "-fno-math-errno", "-Wall", "-Wextra",
             "-Wno-unused-parameter", "-Werror=vla"],
    "msvc": ["/O2", "/std:c11", "/fp:precise"],
}


class BuildKernels(build_ext):
    """build_ext with the flags of the compiler in use, and no ``PyInit`` export."""

    def build_extensions(self) -> None:
        kind = self.compiler.compiler_type
        for ext in self.extensions:
            ext.extra_compile_args = FLAGS.get(kind, FLAGS["unix"])
            ext.libraries = [] if kind == "msvc" else ["m"]
        super().build_extensions()

    def get_export_symbols(self, ext: Extension) -> list[str]:
        return []  # a ctypes library: its kernels are exported by RP_EXPORT, there is no module init


setup(
    ext_modules=[
        Extension(
            "redundpost._native",
            sources=sorted(glob("redundpost/native/*.c")),
            depends=sorted(glob("redundpost/native/*.h")),
        )
    ],
    cmdclass={"build_ext": BuildKernels},
)
