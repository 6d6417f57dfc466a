"""Every ctypes declaration of a compiled kernel against the kernel's C prototype.

ctypes checks nothing against the library: a missing or extra argument, a float passed where the
C takes an integer or an array where it takes a number is undefined behaviour at run time. This
test reads both sides, the exported prototypes of ``redundpost/native/*.c`` as the compiler sees
them (``gcc -aux-info``) and every ``native.function("rp_...", restype, *argtypes)`` call in the
package (an AST walk), and
requires the same kernels with the same arity and, argument by argument, a ctypes type that
passes what the C type takes:

=====================  ==========================================
C (``const``, ``restrict`` ignored)  ctypes declaration
=====================  ==========================================
``double *``           ``native.F64``, ``native.PTR`` (an address), ``POINTER(c_double)``
``int64_t *``          ``native.I64``, ``native.PTR``, ``POINTER(c_int64)``
``uint8_t *``          ``native.U8`` or ``native.PTR``
``int64_t``            ``native.INT``
``double``             ``native.DOUBLE``
``void`` (result)      ``None``
=====================  ==========================================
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

ACCEPTS = {
    "double*": {"F64", "PTR", "POINTER(c_double)"},
    "int64_t*": {"I64", "PTR", "POINTER(c_int64)"},
    "uint8_t*": {"U8", "PTR"},
    "int64_t": {"INT"},
    "double": {"DOUBLE"},
    "void": {"None"},
}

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


def mismatches(protos: dict[str, tuple[str, list[str]]], decls: list[tuple[str, str, list[str], str]]) -> list[str]:
    bad = []
    for name, restype, args, where in decls:
        if name not in protos:
            bad.append(f"{where}: {name} is not an RP_EXPORT function of redundpost/native")
            continue
        c_result, c_args = protos[name]
        if restype not in ACCEPTS.get(c_result, set()):
            bad.append(f"{where}: {name} returns {c_result}, declared {restype}")
        if len(args) != len(c_args):
            bad.append(f"{where}: {name} takes {len(c_args)} arguments, declared with {len(args)}")
            continue
        for i, (py, c) in enumerate(zip(args, c_args), 1):
            if py not in ACCEPTS.get(c, set()):
                bad.append(f"{where}: {name} argument {i} is {c}, declared {py}")
    return bad


def test_every_declaration_matches_its_prototype() -> None:
    protos = c_prototypes()
    decls = python_declarations()
    assert len(protos) > 40 and len(decls) > 40  # both sides were read
    bad = mismatches(protos, decls)
    assert not bad, "\n".join(bad)


def test_every_exported_kernel_is_declared_once_or_used_by_tests() -> None:
    """An exported kernel nothing declares is dead code or a binding that went missing."""
    declared = {name for name, *_ in python_declarations()}
    tests = "\n".join(p.read_text(encoding="utf-8") for p in Path(__file__).resolve().parents[2].rglob("*.py"))
    unused = sorted(name for name in c_prototypes() if name not in declared and f'"{name}"' not in tests)
    assert not unused, f"exported but never declared: {unused}"


def test_the_checker_sees_a_wrong_declaration() -> None:
    """A missing argument, an integer for a double, an array for a number and a kernel that does
    not exist are each reported, on a real prototype (rp_fsum_finite: double (const double *, int64_t))."""
    protos = c_prototypes()
    assert protos["rp_fsum_finite"] == ("double", ["double*", "int64_t"])
    wrong = [("rp_fsum_finite", "DOUBLE", ["F64"], "a"), ("rp_fsum_finite", "INT", ["F64", "INT"], "b"),
             ("rp_fsum_finite", "DOUBLE", ["F64", "F64"], "c"), ("rp_no_such_kernel", "None", [], "d")]
    found = mismatches(protos, wrong)
    assert [line.split(":")[0] for line in found] == ["a", "b", "c", "d"], found
    assert mismatches(protos, [("rp_fsum_finite", "DOUBLE", ["F64", "INT"], "ok")]) == []
    assert _c_type("const double *restrict P") == "double*" and _c_type("int64_t n") == "int64_t"
