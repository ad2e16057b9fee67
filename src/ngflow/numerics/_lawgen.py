"""C code for the steady solver's inner loop, generated from the one law in :mod:`ngflow.rheology.laws`.

The law is written once, in Python, with the elementwise operations of :mod:`ngflow.rheology._ops`. Here it
is *traced*: evaluated on symbolic stand-ins (:class:`Symbol`) for the arrays and for the material's
parameters, which record every operation instead of computing it. The recorded graph is printed as C, one
loop per kernel, operation for operation in the order Python performs them (``-ffp-contract=off`` keeps
each IEEE operation as it is), so the compiled law gives the NumPy law's results bit for bit.

The one operation that is not elementwise-cheap is the power ``|mu - mu_s|**(2 alpha)``. NumPy evaluates it
with SIMD code that is ~5x faster than the C library's scalar ``pow`` and may differ from it in the last
bit; so it is left to NumPy: a traced law is split into *stages* at each array power, the C kernel of one
stage writes the power's base, Python raises it (the same ``ndarray ** float`` the law performs), and the
next stage continues. Branches of the law on material fields that are not numbers (the dimension, whether a
sub-yield factor applies) give one *variant* per combination.

The output is ``_law_generated.h``, included by ``_ckernels.c`` and committed with the package (the C
compiler at install time needs no Python imports). ``tests/test_law_kernels.py`` regenerates it and fails
if it differs from the committed file, so the C can never drift from the law::

    python -m ngflow.numerics._lawgen --write     # after changing ngflow/rheology/laws.py
"""

from __future__ import annotations

import argparse
import itertools
import pathlib
import sys
from dataclasses import dataclass

from ..rheology import _ops
from ..rheology import laws

__all__ = ["Symbol", "trace", "KERNELS", "PARAMETERS", "generate", "HEADER"]

HEADER = pathlib.Path(__file__).with_name("_law_generated.h")

#: Material fields that enter the law as numbers, in the order of the ``params`` vector.
PARAMETERS = ("mu_s", "b", "A", "d", "alpha", "mass", "density", "subyield_scale")


class Graph:
    """Operations recorded by a trace: ``nodes[i] = (op, args, is_array)``; args are node ids or floats."""

    def __init__(self):
        self.nodes: list[tuple[str, tuple, bool]] = []

    def add(self, op: str, args: tuple, is_array: bool) -> "Symbol":
        self.nodes.append((op, args, is_array))
        return Symbol(self, len(self.nodes) - 1)


class Symbol:
    """A traced value: a node of a :class:`Graph`. Arithmetic on it records the operation."""

    __slots__ = ("graph", "id")
    __array_ufunc__ = None   # never let NumPy take a Symbol apart

    def __init__(self, graph: Graph, id_: int):
        self.graph, self.id = graph, id_

    @property
    def is_array(self) -> bool:
        return self.graph.nodes[self.id][2]

    def _op(self, op, *others):
        args = (self.id,) + tuple(_arg(self.graph, o) for o in others)
        return self.graph.add(op, args, _any_array(self.graph, args))

    def _rop(self, op, other):
        args = (_arg(self.graph, other), self.id)
        return self.graph.add(op, args, _any_array(self.graph, args))

    def __add__(self, o): return self._op("+", o)
    def __radd__(self, o): return self._rop("+", o)
    def __sub__(self, o): return self._op("-", o)
    def __rsub__(self, o): return self._rop("-", o)
    def __mul__(self, o): return self._op("*", o)
    def __rmul__(self, o): return self._rop("*", o)
    def __truediv__(self, o): return self._op("/", o)
    def __rtruediv__(self, o): return self._rop("/", o)
    def __neg__(self): return self._op("neg")

    def __pow__(self, o):
        if isinstance(o, Symbol) and o.is_array:
            raise TypeError("the law generator supports powers with a scalar exponent only")
        return self._op("pow", o)

    def __rpow__(self, o):
        raise TypeError("the law generator supports powers of traced values only")

    def __bool__(self):
        raise TypeError("a traced value has no truth value: the law may branch on the dimension and on "
                        "flags only (see ngflow.numerics._lawgen)")

    def __eq__(self, other):   # (the default would compare identities and let a branch on values pass)
        raise TypeError("a traced value cannot be compared: the law may branch on the dimension and on flags "
                        "only (see ngflow.numerics._lawgen)")

    __ne__ = __eq__
    __hash__ = None


def _arg(graph, value):
    if isinstance(value, Symbol):
        if value.graph is not graph:
            raise TypeError("values of two traces mixed")
        return value.id
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"the law generator traces numbers only, got {type(value).__name__}")
    return float(value)


def _any_array(graph, args) -> bool:
    return any(isinstance(a, int) and graph.nodes[a][2] for a in args)


class _Flag(Symbol):
    """``subyield_scale``: a number in the law's arithmetic whose comparison with 1 is the variant's flag."""

    __slots__ = ("flag",)

    def __init__(self, graph, id_, differs_from_one: bool):
        super().__init__(graph, id_)
        self.flag = differs_from_one

    def __ne__(self, other):
        if other != 1.0:
            raise TypeError("the law may compare subyield_scale with 1 only")
        return self.flag

    def __eq__(self, other):
        return not self.__ne__(other)

    __hash__ = None


class _TracedMaterial:
    """A material whose numeric fields are symbols; ``dimension`` is a plain int (one variant each)."""

    def __init__(self, graph: Graph, dimension: int, below: bool):
        self.dimension = dimension
        for name in PARAMETERS:
            graph.nodes.append(("param", (PARAMETERS.index(name),), False))
            node = len(graph.nodes) - 1
            setattr(self, name, _Flag(graph, node, below) if name == "subyield_scale" else Symbol(graph, node))


def _maximum(x, y):
    return x._op("max", y) if isinstance(x, Symbol) else y._rop("max", x)


#: The law's elementwise operations on traced values.
SYMBOLIC = _ops.Ops(asarray=lambda x: x, maximum=_maximum, heaviside=lambda x: x._op("heaviside"),
                    abs=lambda x: x._op("abs"), sqrt=lambda x: x._op("sqrt"))


_ops.register_ops(lambda v: isinstance(v, Symbol), SYMBOLIC)


@dataclass(frozen=True)
class Kernel:
    """A law function to compile: its name here, the function, its array inputs and its outputs; the
    function takes the inputs in order with the material inserted at position ``material_at``."""

    name: str
    function: object
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    material_at: int = 2


#: The law functions the steady solver calls in its loops (inputs: friction, pressure, excess mu - mu_s),
#: then the inertial number of its result (appended: the kernels' table indices above stay as they were).
KERNELS = (
    Kernel("nonlocal", laws.nonlocal_coefficients, ("mu", "pressure", "excess"), ("k", "dk", "gl", "dgl")),
    Kernel("local", laws.local_fluidity_derivatives, ("mu", "pressure", "excess"), ("gl", "dgl", "dgl_dp")),
    Kernel("inertial", laws.inertial_number, ("shear_rate", "pressure"), ("inertial",)),
)

#: Variants: (dimension, subyield_scale != 1).
VARIANTS = tuple(itertools.product((2, 3), (False, True)))


def trace(kernel: Kernel, dimension: int, below: bool):
    """``(graph, input ids, output ids)`` of one variant of a kernel."""
    graph = Graph()
    material = _TracedMaterial(graph, dimension, below)
    inputs = []
    for i, _ in enumerate(kernel.inputs):
        inputs.append(graph.add("input", (i,), True))
    args = list(inputs)
    args.insert(kernel.material_at, material)   # e.g. f(mu, pressure, material, excess)
    result = kernel.function(*args)
    outputs = (result,) if isinstance(result, Symbol) else tuple(result)
    if len(outputs) != len(kernel.outputs):
        raise TypeError(f"{kernel.name}: the law returned {len(outputs)} values, expected {len(kernel.outputs)}")
    ids = []
    for out in outputs:
        if not (isinstance(out, Symbol) and out.is_array):
            raise TypeError(f"{kernel.name}: an output does not depend on the arrays")
        ids.append(out.id)
    return graph, [s.id for s in inputs], ids


# ---------------------------------------------------------------------------------------------------------
# printing C

_C_BINARY = {"+": "+", "-": "-", "*": "*", "/": "/"}


def _expr(graph, node, name) -> str:
    op, args, _ = graph.nodes[node]
    a = [name(x) if isinstance(x, int) else _float(x) for x in args]
    if op in _C_BINARY:
        return f"{a[0]} {_C_BINARY[op]} {a[1]}"
    if op == "neg":
        return f"-{a[0]}"
    if op == "abs":
        return f"fabs({a[0]})"
    if op == "sqrt":
        return f"sqrt({a[0]})"
    if op == "heaviside":   # NumPy's greater(x, 0) as 1.0 / 0.0 (NaN gives 0)
        return f"({a[0]} > 0.0 ? 1.0 : 0.0)"
    if op == "max":         # NumPy's maximum: NaN in either argument propagates
        return f"law_maximum({a[0]}, {a[1]})"
    if op == "pow":         # scalar ** scalar (Python's float power is the C library's pow)
        return f"pow({a[0]}, {a[1]})"
    raise ValueError(op)


def _float(v: float) -> str:
    text = repr(float(v))
    return text if ("." in text or "e" in text) else text + ".0"


def _needed(graph, roots, through_powers: bool = False) -> set:
    """The nodes ``roots`` depend on (themselves included); an array power is where a stage starts, so
    its operands are not followed unless ``through_powers``."""
    seen, stack = set(), list(roots)
    while stack:
        n = stack.pop()
        if n in seen:
            continue
        seen.add(n)
        op, args, is_array = graph.nodes[n]
        if op == "pow" and is_array and not through_powers:
            continue      # an array power is an input of its stage, computed by NumPy
        stack.extend(_operands(op, args))
    return seen


def _operands(op, args):
    """The node ids among a node's arguments (a param's or an input's argument is its index)."""
    return () if op in ("param", "input") else tuple(a for a in args if isinstance(a, int))


def _stages(graph, outputs):
    """Array powers in the order of their stages: list of lists of pow node ids."""
    depth = {}
    for n, (op, args, is_array) in enumerate(graph.nodes):
        d = max([depth[a] for a in _operands(op, args)] + [0])
        depth[n] = d + (1 if op == "pow" and is_array else 0)
    # only the powers the outputs need
    needed = _needed(graph, outputs, through_powers=True)
    powers = [n for n in sorted(needed) if graph.nodes[n][0] == "pow" and graph.nodes[n][2]]
    levels = sorted({depth[n] for n in powers})
    return [[n for n in powers if depth[n] == lv] for lv in levels]


def _namer(graph, powered=()):
    """The C name of a node: a parameter ``pK``, an input ``inK[i]``, a power computed by NumPy ``pwK[i]``,
    a scalar temporary ``sN`` (hoisted out of the loop) or an array temporary ``tN``."""
    def name(x):
        op, args, is_array = graph.nodes[x]
        if op == "param":
            return f"p{args[0]}"
        if op == "input":
            return f"in{args[0]}[i]"
        if x in powered:
            return f"pw{list(powered).index(x)}[i]"
        return f"t{x}" if is_array else f"s{x}"
    return name


def _scalar_lines(graph, nodes, name) -> list[str]:
    """Declarations of the scalar nodes among ``nodes``, in order: parameters read from ``par``, then
    the expressions of the others."""
    lines = []
    for x in sorted(n for n in nodes if not graph.nodes[n][2]):
        op, args, _ = graph.nodes[x]
        if op == "param":
            lines.append(f"    const double p{args[0]} = par[{args[0]}];   /* {PARAMETERS[args[0]]} */")
        else:
            lines.append(f"    const double s{x} = {_expr(graph, x, name)};")
    return lines


def _function(graph, inputs, roots, powered, fname) -> list[str]:
    """One C loop computing ``roots`` (array nodes) from the inputs, the params and the ``powered`` arrays:
    a loop function whose arrays are ``restrict`` parameters (which lets the compiler vectorise it), and
    ``fname`` with the table's uniform signature, which unpacks the arrays and calls it."""
    need = _needed(graph, roots)
    arrays = sorted(x for x in need if graph.nodes[x][2])
    used_inputs = sorted(graph.nodes[x][1][0] for x in need if graph.nodes[x][0] == "input")
    name = _namer(graph, powered)

    params = ([f"const double *restrict in{i}" for i in used_inputs]
              + [f"const double *restrict pw{j}" for j in range(len(powered))]
              + [f"double *restrict out{j}" for j in range(len(roots))])
    lines = [f"static void\n{fname}_loop(Py_ssize_t n, const double *restrict par,",
             "        " + ", ".join(params) + ")", "{", "    (void)par;"]
    lines += _scalar_lines(graph, need, name)
    lines.append("    for (Py_ssize_t i = 0; i < n; i++) {")
    for x in arrays:
        if graph.nodes[x][0] == "input" or x in powered:
            continue
        lines.append(f"        const double t{x} = {_expr(graph, x, name)};")
    for j, r in enumerate(roots):
        lines.append(f"        out{j}[i] = {name(r)};")
    lines += ["    }", "}", ""]
    call = ([f"in[{i}]" for i in used_inputs] + [f"in[{len(inputs) + j}]" for j in range(len(powered))]
            + [f"out[{j}]" for j in range(len(roots))])
    lines += [f"static void\n{fname}(Py_ssize_t n, const double *par, const double *const *in, double *const *out)",
              "{", "    (void)in;", f"    {fname}_loop(n, par, {', '.join(call)});", "}"]
    return lines


def _exponents(graph, pows, fname) -> list[str]:
    """A C function writing each array power's (scalar) exponent, stage by stage."""
    lines = [f"static void\n{fname}(const double *restrict par, double *restrict exps)", "{",
             "    (void)par; (void)exps;"]
    flat = [p for level in pows for p in level]
    roots = [graph.nodes[p][1][1] for p in flat]
    need = set()
    for r in roots:
        if isinstance(r, int):
            need |= _needed(graph, [r])
    name = _namer(graph)
    lines += _scalar_lines(graph, need, name)
    for j, r in enumerate(roots):
        lines.append(f"    exps[{j}] = {name(r) if isinstance(r, int) else _float(r)};")
    lines.append("}")
    return lines


def generate() -> str:
    """The text of ``_law_generated.h``."""
    out = [
        "/* GENERATED by ngflow.numerics._lawgen from ngflow/rheology/laws.py: do not edit.",
        " * Regenerate with `python -m ngflow.numerics._lawgen --write` (tests/test_law_kernels.py checks it). */",
        "",
        "static inline double",
        "law_maximum(double a, double b)",
        "{",
        "    /* NumPy's maximum: a NaN argument is returned, b when equal; | (not ||) leaves no branch, so that",
        "     * the loops vectorise */",
        "    return ((a > b) | (a != a)) ? a : b;",
        "}",
        "",
        "typedef void (*law_stage_fn)(Py_ssize_t, const double *, const double *const *, double *const *);",
        "typedef void (*law_exponent_fn)(const double *, double *);",
        "",
        f"#define LAW_NPARAMS {len(PARAMETERS)}",
        f"#define LAW_NVARIANTS {len(VARIANTS)}",
        f"#define LAW_NKERNELS {len(KERNELS)}",
        "#define LAW_MAX_STAGES 2",
        "#define LAW_MAX_ARRAYS 8",
        "",
        "typedef struct {",
        "    int n_inputs, n_outputs, n_stages;      /* n_stages - 1 array powers in sequence */",
        "    int n_powers[LAW_MAX_STAGES];           /* powers whose bases stage s writes (last stage: 0) */",
        "    law_stage_fn stage[LAW_MAX_STAGES];",
        "    law_exponent_fn exponents;",
        "} LawKernel;",
        "",
    ]
    table = []
    emitted: dict[str, str] = {}   # a function's text with its name blanked -> the name it was emitted as

    def emit(lines: list[str], name: str) -> str:
        """Emit a function once: a variant whose code is another's (the sub-yield flag where the kernel
        does not read it, a stage that is the same in both) refers to the first."""
        key = "\n".join(lines).replace(name, "@")
        if key not in emitted:
            emitted[key] = name
            out.extend(lines)
            out.append("")
        return emitted[key]

    for ki, kernel in enumerate(KERNELS):
        for vi, (dim, below) in enumerate(VARIANTS):
            graph, inputs, outputs = trace(kernel, dim, below)
            pows = _stages(graph, outputs)
            if len(pows) + 1 > 2:
                raise TypeError(f"{kernel.name}: powers of powers need more stages than the C table has")
            tag = f"law_{kernel.name}_{dim}d_{'below' if below else 'plain'}"
            powered: list[int] = []
            stage_names, n_powers = [], []
            for s, level in enumerate(pows + [None]):
                roots = outputs if level is None else [graph.nodes[p][1][0] for p in level]
                fname = f"{tag}_stage{s}"
                stage_names.append(emit(_function(graph, inputs, roots, list(powered), fname), fname))
                n_powers.append(0 if level is None else len(level))
                if level is not None:
                    powered.extend(level)
            exponents = emit(_exponents(graph, pows, f"{tag}_exponents"), f"{tag}_exponents")
            stages = ", ".join(stage_names + ["NULL"] * (2 - len(stage_names)))
            counts = ", ".join(str(c) for c in n_powers + [0] * (2 - len(n_powers)))
            table.append(f"    /* {kernel.name}, dimension {dim}, sub-yield factor {'applied' if below else 'none'} */\n"
                         f"    {{{len(inputs)}, {len(outputs)}, {len(stage_names)}, {{{counts}}}, {{{stages}}}, "
                         f"{exponents}}},")
    quoted = lambda names: ", ".join(f'"{n}"' for n in names)   # noqa: E731
    out.append(f"static const char *const LAW_KERNEL_NAMES[LAW_NKERNELS] = {{{quoted(k.name for k in KERNELS)}}};")
    out.append(f"static const char *const LAW_PARAMETER_NAMES[LAW_NPARAMS] = {{{quoted(PARAMETERS)}}};")
    out.append("/* variant: (dimension, sub-yield factor applied) */")
    out.append(f"static const int LAW_VARIANTS[LAW_NVARIANTS][2] = "
               f"{{{', '.join(f'{{{d}, {int(b)}}}' for d, b in VARIANTS)}}};")
    out.append("")
    out.append("/* LAW_TABLE[kernel * LAW_NVARIANTS + variant] */")
    out.append("static const LawKernel LAW_TABLE[LAW_NKERNELS * LAW_NVARIANTS] = {")
    out.extend(table)
    out.append("};")
    out.append("")
    return "\n".join(out)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m ngflow.numerics._lawgen",
                                     description="Generate the steady solver's compiled law from the Python law.")
    parser.add_argument("--write", action="store_true", help=f"write {HEADER.name} (default: print it)")
    args = parser.parse_args(argv)
    text = generate()
    if args.write:
        HEADER.write_text(text)
        print(f"wrote {HEADER}")
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
