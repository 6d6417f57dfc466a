"""Every ctypes declaration of a compiled kernel checked by the compiler, as a call.

ctypes checks nothing against the library: a missing or extra argument, a float passed where the
C takes an integer or an array where it takes a number is undefined behaviour at run time. So the
compiler checks every declaration as a call (what cffi's API mode does at build time): the
``native.function("rp_...", restype, *argtypes)`` calls of the package are read by an AST walk,
and for each C file a translation unit that includes it calls each kernel declared from Python
with arguments of the C types the ctypes declaration passes:

=====================================  ==========================
ctypes declaration                     C argument passed
=====================================  ==========================
``native.F64``, ``POINTER(c_double)``  ``double *``
``native.I64``, ``POINTER(c_int64)``   ``int64_t *``
``native.U8``                          ``uint8_t *``
``native.PTR`` (an address)            ``void *``
``native.INT``                         ``int64_t`` (a variable)
``native.DOUBLE``                      ``double`` (a variable)
restype ``None`` / ``INT`` / ``DOUBLE``  result ``void`` / ``int64_t`` / ``double``
=====================================  ==========================

compiled with ``-Werror`` for pointer mismatches and implicit number conversions, by gcc and by
clang where present, the result type asserted. A wrong arity, an array for a number, an integer
for a double or a wrong result type is a compile error naming the declaration. The exported
kernels themselves are listed by the compiler too (``gcc -aux-info``), so none goes undeclared.
"""

from __future__ import annotations

import ast
import functools
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[3] / "redundpost"


_PROTOTYPE = re.compile(r"RP_EXPORT\s+(?:RP_FMA_CLONES\s+)?([A-Za-z_][A-Za-z0-9_]*\s*\**)\s*"
                        r"(rp_[A-Za-z0-9_]+)\s*\(([^)]*)\)", re.S)


def _c_type(text: str) -> str:
    """``const double *restrict name`` -> ``double*``; ``int64_t n`` -> ``int64_t``."""
    words = re.sub(r"\b(const|restrict)\b", " ", text).replace("*", " * ").split()
    stars = words.count("*")
    names = [w for w in words if w != "*"]
    base = names[0] if len(names) >= 1 else ""
    if len(names) == 1 and stars == 0 and base != "void":
        raise AssertionError(f"a parameter without a name or type: {text!r}")
    return base + "*" * stars


@functools.cache
def c_prototypes() -> dict[str, tuple[str, list[str]]]:
    """``name: (result, [argument types])`` of every function the C files export, as the compiler
    sees them: ``gcc -aux-info`` writes each function definition's prototype after preprocessing
    (macros, ``#if`` branches and typedef names resolved as they are in the build), so no
    declaration hidden behind a macro is misread. Each must also be an ``RP_EXPORT`` in the source."""
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc is not installed: the prototypes are read from the compiler")
    found: dict[str, tuple[str, list[str]]] = {}
    native = PACKAGE / "native"
    with tempfile.TemporaryDirectory() as tmp:
        for path in sorted(native.glob("*.c")):
            aux = Path(tmp) / f"{path.stem}.aux"
            run = subprocess.run([gcc, "-std=c99", "-fsyntax-only", "-aux-info", str(aux), f"-I{native}", str(path)],
                                 capture_output=True, text=True)
            assert run.returncode == 0, run.stderr[-1000:]
            text = re.sub(r"/\*.*?\*/", " ", path.read_text(encoding="utf-8"), flags=re.S)
            exported = {name for _, name, _ in _PROTOTYPE.findall(text)}
            for line in aux.read_text(encoding="utf-8").splitlines():
                m = _AUX.match(line)
                if m is None or Path(m["file"]).resolve() != path.resolve():
                    continue  # a declaration from a header, or a static function
                result, name, params = m["result"], m["name"], m["params"]
                assert name in exported, f"{path.name}: {name} is defined extern without RP_EXPORT"
                args = [] if params.strip() in ("", "void") else [_c_type(p) for p in params.split(",")]
                assert name not in found, f"{name} exported twice"
                found[name] = (_c_type(result + " r"), args)
            assert exported <= set(found), f"{path.name}: RP_EXPORT not seen by the compiler: {exported - set(found)}"
    return found


_AUX = re.compile(r"/\* (?P<file>[^:]+):\d+:NF \*/ extern (?P<result>[A-Za-z_][A-Za-z0-9_ ]*?\s*\**)\s*"
                  r"(?P<name>rp_[A-Za-z0-9_]+) \((?P<params>[^)]*)\);")


def _ctypes_name(node: ast.expr) -> str:
    if isinstance(node, ast.Constant) and node.value is None:
        return "None"
    if isinstance(node, ast.Attribute):
        return node.attr
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Call) and _ctypes_name(node.func) == "POINTER" and len(node.args) == 1:
        return f"POINTER({_ctypes_name(node.args[0])})"
    return ast.dump(node)


@functools.cache
def python_declarations() -> list[tuple[str, str, list[str], str]]:
    """``(kernel, restype, argtypes, where)`` of every ``native.function(...)`` call; a call whose
    kernel name is a parameter of the function around it (``add_function(name)``) is a template,
    declared once per call of that function with a literal name."""
    out: list[tuple[str, str, list[str], str]] = []
    templates: dict[str, tuple[str, list[str]]] = {}
    texts = {path: path.read_text(encoding="utf-8") for path in sorted(PACKAGE.rglob("*.py"))}
    trees = {path: ast.parse(text, str(path)) for path, text in texts.items() if "native.function(" in text}
    for path, tree in trees.items():
        tuples = {t.id: stmt.value.elts for stmt in tree.body if isinstance(stmt, ast.Assign)
                  and isinstance(stmt.value, ast.Tuple) for t in stmt.targets if isinstance(t, ast.Name)}
        functions = [f for f in ast.walk(tree) if isinstance(f, ast.FunctionDef)]
        for node in ast.walk(tree):
            if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                    and node.func.attr == "function" and isinstance(node.func.value, ast.Name)
                    and node.func.value.id == "native"):
                continue
            where = f"{path.relative_to(PACKAGE.parent)}:{node.lineno}"
            types = _argtypes(node.args[1:], tuples, where)
            first = node.args[0]
            if isinstance(first, ast.Constant) and isinstance(first.value, str):
                out.append((first.value, types[0], types[1:], where))
                continue
            around = [f for f in functions if f.lineno <= node.lineno <= (f.end_lineno or f.lineno)
                      and isinstance(first, ast.Name) and first.id in {a.arg for a in f.args.args}]
            assert around, f"{where}: the kernel's name must be a literal or the parameter of its function"
            templates[around[-1].name] = (types[0], types[1:])
    callers = {path: ast.parse(text, str(path)) for path, text in texts.items()
               if any(f"{name}(" in text for name in templates)}
    for path, tree in callers.items():
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant):
                callee = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", None)
                if callee in templates and isinstance(node.args[0].value, str):
                    restype, args = templates[callee]
                    out.append((node.args[0].value, restype, args, f"{path.relative_to(PACKAGE.parent)}:{node.lineno}"))
    return out


def _argtypes(nodes: list[ast.expr], tuples: dict[str, list[ast.expr]], where: str) -> list[str]:
    args: list[ast.expr] = []
    for a in nodes:
        if isinstance(a, ast.Starred) and isinstance(a.value, ast.BinOp):  # *[native.F64] * 4
            seq, count = a.value.left, a.value.right
            assert isinstance(a.value.op, ast.Mult) and isinstance(seq, ast.List) and \
                isinstance(count, ast.Constant), f"{where}: unpack [type] * n or a tuple name"
            args += seq.elts * count.value
        elif isinstance(a, ast.Starred):  # a module-level tuple of argument types
            assert isinstance(a.value, ast.Name) and a.value.id in tuples, \
                f"{where}: unpack only a tuple of types assigned in the module"
            args += tuples[a.value.id]
        else:
            args.append(a)
    return [_ctypes_name(a) for a in args]


def test_every_exported_kernel_is_declared_once_or_used_by_tests() -> None:
    """An exported kernel nothing declares is dead code or a binding that went missing."""
    declared = {name for name, *_ in python_declarations()}
    tests = "\n".join(p.read_text(encoding="utf-8") for p in Path(__file__).resolve().parents[2].rglob("*.py"))
    unused = sorted(name for name in c_prototypes() if name not in declared and f'"{name}"' not in tests)
    assert not unused, f"exported but never declared: {unused}"



C_ARG = {"F64": "double *", "POINTER(c_double)": "double *", "I64": "int64_t *", "POINTER(c_int64)": "int64_t *",
         "U8": "uint8_t *", "PTR": "void *", "INT": "int64_t", "DOUBLE": "double"}
C_RESULT = {"None": "void", "INT": "int64_t", "DOUBLE": "double"}
STRICT = ["-std=c11", "-fsyntax-only", "-Werror", "-Wconversion", "-Wincompatible-pointer-types",
          "-Wint-conversion", "-Wno-unused-function", "-Wno-sign-conversion"]


def call_unit(source: Path, decls: list[tuple[str, str, list[str], str]]) -> str:
    """A translation unit that includes ``source`` and calls each of ``decls`` (kernel, restype,
    argtypes, where) as its ctypes declaration passes the arguments; the result's type is asserted
    with ``__builtin_types_compatible_p`` (gcc and clang)."""
    lines = [f'#include "{source}"', ""]
    for k, (name, restype, args, where) in enumerate(decls):
        params = ", ".join(f"{C_ARG.get(a, 'struct unknown_ctypes_type')} a{i}" for i, a in enumerate(args))
        call = f"{name}({', '.join(f'a{i}' for i in range(len(args)))})"
        result = C_RESULT.get(restype, "struct unknown_ctypes_type")
        lines += [f"/* {where} */",
                  f"void rp_check_{k}({params or 'void'});",
                  f"void rp_check_{k}({params or 'void'}) {{",
                  f'    _Static_assert(__builtin_types_compatible_p(__typeof__({call}), {result}), '
                  f'"{where}: {name} does not return {result}");',
                  f"    {call};" if result == "void" else f"    {result} r = {call}; (void)r;",
                  "}", ""]
    return "\n".join(lines)


def compile_errors(compiler: str, source: Path, decls: list[tuple[str, str, list[str], str]]) -> str:
    """The compiler's diagnostics for :func:`call_unit` (empty when it compiles)."""
    with tempfile.TemporaryDirectory() as tmp:
        unit = Path(tmp) / f"calls_{source.stem}.c"
        unit.write_text(call_unit(source.resolve(), decls), encoding="utf-8")
        run = subprocess.run([compiler, *STRICT, f"-I{source.parent}", str(unit)], capture_output=True, text=True)
        return "" if run.returncode == 0 else (run.stderr or run.stdout or f"exit {run.returncode}")


def _compilers() -> list[str]:
    found = [c for c in ("gcc", "clang") if shutil.which(c)]
    if not found:
        pytest.skip("no C compiler: the calls are checked by gcc or clang")
    return found


def test_the_compiler_accepts_every_declaration_as_a_call() -> None:
    """Every ``native.function`` declaration, called with the C types it passes, compiles without a
    warning against the kernel's own definition, with every compiler present."""
    home = {name: path for path in sorted((PACKAGE / "native").glob("*.c"))
            for _, name, _ in _PROTOTYPE.findall(re.sub(r"/\*.*?\*/", " ", path.read_text(encoding="utf-8"), flags=re.S))}
    decls = python_declarations()
    unknown = [d for d in decls if d[0] not in home]
    assert not unknown, f"declared, not exported by any C file: {unknown}"
    checked = 0
    for compiler in _compilers():
        for path in sorted(set(home.values())):
            own = [d for d in decls if home[d[0]] == path]
            if own:
                errors = compile_errors(compiler, path, own)
                assert not errors, f"{compiler}, {path.name}:\n{errors[-3000:]}"
                checked += len(own)
    assert checked == len(decls) * len(_compilers()) and len(decls) > 40  # every declaration, by each compiler


@pytest.mark.parametrize("wrong", [
    ("rp_fsum_finite", "DOUBLE", ["F64"], "too few arguments"),
    ("rp_fsum_finite", "DOUBLE", ["F64", "INT", "INT"], "too many arguments"),
    ("rp_fsum_finite", "INT", ["F64", "INT"], "an integer result for a double"),
    ("rp_fsum_finite", "DOUBLE", ["F64", "DOUBLE"], "a double for an int64_t"),
    ("rp_fsum_finite", "DOUBLE", ["I64", "INT"], "an int64 array for a double array"),
    ("rp_fsum_finite", "DOUBLE", ["INT", "INT"], "a number for an array"),
    ("rp_fsum_finite", "None", ["F64", "INT"], "no result for a double"),
])
def test_the_compiler_refuses_a_wrong_declaration(wrong) -> None:
    """Each kind of mistake on a real kernel (rp_fsum_finite: double (const double *, int64_t)) is a
    compile error, by every compiler present."""
    source = PACKAGE / "native" / "fsum.c"
    for compiler in _compilers():
        assert compile_errors(compiler, source, [wrong]) != "", f"{compiler} accepted {wrong[3]}"


def test_the_compiler_accepts_the_right_declaration() -> None:
    """The check of the refusals above compiles the right declaration of the same kernel."""
    for compiler in _compilers():
        assert compile_errors(compiler, PACKAGE / "native" / "fsum.c", [("rp_fsum_finite", "DOUBLE", ["F64", "INT"], "ok")]) == ""
