"""An atlas as C99 (`pendjax atlas export ATLAS --c DIR`): one header and one source file that
answer a state at a condition with the label, margin and UNDECIDED share of
`pendjax.lookup.Lookup`, with no dynamic allocation, no mutable global state and no dependency
beyond <math.h> and <stdint.h> (docs/atlas-format.md, "The C export", is the ABI).

The classifier rule is not written again here: each sweep's rule is recorded by
`pendjax.atlas.scalar` (`ScalarSweep.record`: straight-line Python of the query's floats, the
sweep's axes and node columns as tuple constants), and this module translates that record, parsed
with `ast`, into C operation by operation: a local per assignment (int64_t, int for truth values
or double, by the same promotion rules as Python's), the tuple constants as `static const`
arrays, Python's `bisect_right` as the same bisection. An operation it cannot translate raises
`ExportError` naming it, so a change of the rule either reaches the C or stops the export. The
float64 operations are the record's, in its order, so the answers are Lookup's bit for bit where
the C compiler does not contract a product and a sum into a fused multiply-add (ISO C modes such
as `-std=c99` do not; `-ffp-contract=off` says so explicitly).
"""

from __future__ import annotations

import ast
import builtins
import json
import math
import pathlib
import re
from bisect import bisect_right

from .. import __version__
from .._outputs import atomic_write
from ..conventions import CONDITION_NAMES, Label
from . import envelope_c, scalar
from .layout import Data, SweepMeta
from .lookup import read_sweeps
from .store import open_atlas
from .store.schema import is_parameter

MODES = ("error", "clip", "nan")
"""Lookup's `out_of_range` modes, numbered 0, 1, 2 in the C enumeration `<P>_out_of_range`."""

STATUS = ("OK", "OUT_OF_RANGE", "NO_SWEEP", "BAD_ARGUMENT")
"""The C function's return codes, numbered 0.. (docs/atlas-format.md)."""

_CTYPE = {"bool": "int", "int": "int64_t", "double": "double"}
_ARITHMETIC = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*"}
_LOGICAL = {ast.BitAnd: "&", ast.BitOr: "|"}
_COMPARE = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!="}


class ExportError(ValueError):
    """The atlas cannot be exported: an operation of the recorded rule without a C translation,
    or a sweep name that makes no C identifier."""


def identifier(name: str) -> str:
    """`name` as the upper-case part of a C identifier (a non-alphanumeric character: `_`)."""
    return re.sub(r"\W", "_", name, flags=re.ASCII).upper()


def _double(x: float) -> str:
    """A C double literal of exactly `x` (shortest round trip; ±inf, NaN by <math.h>'s macros)."""
    x = float(x)
    if math.isnan(x):
        return "NAN"
    if math.isinf(x):
        return "INFINITY" if x > 0 else "(-INFINITY)"
    text = repr(x)
    return text if "." in text or "e" in text else text + ".0"


class _Tables:
    """The constants of a sweep's records as `static const` arrays, one per constant object (the
    sweep's programs share them), named `<p>_s<sweep>_t<k>`."""

    def __init__(self, prefix: str):
        self.prefix, self.lines, self._names = prefix, [], {}

    def array(self, value, sweep: int) -> tuple[str, str, int]:
        """(C name, element type, length) of tuple constant `value`."""
        if id(value) not in self._names:
            ints = all(type(v) in (int, bool) for v in value)
            name = f"{self.prefix}_s{sweep}_t{len(self._names)}"
            kind = "int" if ints else "double"
            items = [str(int(v)) if ints else _double(v) for v in value]
            body = ",\n".join("    " + ", ".join(items[k:k + 6]) for k in range(0, len(items), 6))
            self.lines.append(f"static const {_CTYPE[kind]} {name}[{len(items)}] = {{\n{body}\n}};")
            self._names[id(value)] = (name, kind, len(items), value)  # held: the id stays its own
        return self._names[id(value)][:3]


def _live(assignments: list, returned) -> list:
    """The assignments that the returned values depend on (an unused local would be a warning of
    the C compiler), in their order."""
    needed = {n.id for n in ast.walk(returned) if isinstance(n, ast.Name)}
    live = []
    for node in reversed(assignments):
        targets = {n.id for t in getattr(node, "targets", ()) for n in ast.walk(t)
                   if isinstance(n, ast.Name)}
        if not isinstance(node, ast.Assign) or targets & needed:
            live.append(node)
            needed |= {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}
    return live[::-1]


class _Translation:
    """One record (`scalar._Trace`) as the body of a C function `void f(args..., double out[])`:
    every output stored as a double (labels and truth values are small integers, exact)."""

    def __init__(self, trace, tables: _Tables, sweep: int, prefix: str):
        self.constants, self.tables, self.sweep, self.prefix = trace.constants, tables, sweep, prefix
        self.types = {name: "double" for name in trace.arguments}
        self.arguments = list(trace.arguments)
        self.body: list[str] = []
        tree = ast.parse(trace.source())
        (function,) = tree.body
        *assignments, returned = function.body
        for node in _live(assignments, returned):
            if not (isinstance(node, ast.Assign) and len(node.targets) == 1
                    and isinstance(node.targets[0], ast.Name)):
                self._refuse(node, "statement")
            text, kind = self.expression(node.value)
            name = node.targets[0].id
            self.types[name] = kind
            self.body.append(f"    const {_CTYPE[kind]} {name} = {text};")
        if not (isinstance(returned, ast.Return) and isinstance(returned.value, ast.Tuple)):
            self._refuse(returned, "statement")
        self.outputs = [self.expression(x) for x in returned.value.elts]

    def _refuse(self, node, what: str = "operation"):
        raise ExportError(f"the recorded classifier rule holds the {what} {type(node).__name__} "
                          f"({ast.unparse(node)}), which the C export cannot translate; teach "
                          f"pendjax.atlas.export_c its C")

    def _constant(self, node: ast.Name):
        """The constant object a global name of the record stands for (a builtin: itself)."""
        if node.id in self.constants:
            return self.constants[node.id]
        if hasattr(builtins, node.id):
            return getattr(builtins, node.id)
        raise ExportError(f"the recorded classifier rule reads {node.id!r}, which it never set")

    def _array(self, node) -> tuple[str, str, int]:
        value = self._constant(node) if isinstance(node, ast.Name) else None
        if not isinstance(value, tuple):
            self._refuse(node, "indexed value")
        return self.tables.array(value, self.sweep)

    def expression(self, node) -> tuple[str, str]:
        """(C text, type: "bool", "int" or "double") of one expression of the record."""
        if isinstance(node, ast.Name):
            if node.id in self.types:
                return node.id, self.types[node.id]
            return self._number(self._constant(node), node)
        if isinstance(node, ast.Constant):
            return self._number(node.value, node)
        if isinstance(node, ast.UnaryOp):
            text, kind = self.expression(node.operand)
            if isinstance(node.op, ast.USub):
                return f"(-{text})", "int" if kind == "bool" else kind
            if isinstance(node.op, ast.Not):
                return f"(!{text})", "bool"
        if isinstance(node, ast.BinOp):
            return self._binary(node)
        if isinstance(node, ast.Compare) and len(node.ops) == 1 and type(node.ops[0]) in _COMPARE:
            (a, _), (b, _) = self.expression(node.left), self.expression(node.comparators[0])
            return f"({a} {_COMPARE[type(node.ops[0])]} {b})", "bool"
        if isinstance(node, ast.IfExp):
            (c, _), (a, ka), (b, kb) = map(self.expression, (node.test, node.body, node.orelse))
            kind = ka if ka == kb else "double" if "double" in (ka, kb) else "int"
            return f"({c} ? {a} : {b})", kind
        if isinstance(node, ast.Subscript):
            name, kind, _ = self._array(node.value)
            index, index_kind = self.expression(node.slice)
            if index_kind == "double":
                self._refuse(node, "index by a float")
            return f"{name}[{index}]", kind
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and not node.keywords:
            return self._call(node)
        self._refuse(node)

    def _number(self, value, node) -> tuple[str, str]:
        if type(value) is bool:
            return str(int(value)), "bool"
        if isinstance(value, int):
            return str(value), "int"
        if isinstance(value, float):
            return _double(value), "double"
        self._refuse(node, "constant")

    def _binary(self, node: ast.BinOp) -> tuple[str, str]:
        (a, ka), (b, kb) = self.expression(node.left), self.expression(node.right)
        op = type(node.op)
        if op in _ARITHMETIC:
            kind = "double" if "double" in (ka, kb) else "int"
            return f"({a} {_ARITHMETIC[op]} {b})", kind
        if op is ast.Div:  # Python's true division: a float whatever the operands
            return f"((double){a} / {b})", "double"
        if op in _LOGICAL and "double" not in (ka, kb):
            return f"({a} {_LOGICAL[op]} {b})", "bool" if ka == kb == "bool" else "int"
        self._refuse(node)

    def _call(self, node: ast.Call) -> tuple[str, str]:
        function = self._constant(node.func)
        if function is bisect_right and len(node.args) == 2:
            name, _, n = self._array(node.args[0])
            x, _ = self.expression(node.args[1])
            return f"{self.prefix}_bisect_right({name}, {n}, {x})", "int"
        if function is abs and len(node.args) == 1:
            x, kind = self.expression(node.args[0])
            return (f"fabs({x})", kind) if kind == "double" else (f"({x} < 0 ? -{x} : {x})", kind)
        self._refuse(node, "call")

    def function(self, name: str) -> str:
        """The C definition of `static void name(double arguments..., double out[])`."""
        head = ", ".join(f"double {a}" for a in self.arguments)
        stores = [f"    out[{k}] = (double){text};" for k, (text, _) in enumerate(self.outputs)]
        return "\n".join([f"static void {name}({head}, double out[{len(self.outputs)}])", "{",
                          *self.body, *stores, "}"])


# -- the files -------------------------------------------------------------------------------------


def _record(sweep: scalar.ScalarSweep, what: str, outputs: int):
    """The record of `sweep`'s rule with every condition argument given, checked to return
    `outputs` values (the C interface's: label, margin, undecided share, error bound, confident,
    inside; or covers)."""
    trace = sweep.record((True,) * len(CONDITION_NAMES), what)
    if len(trace.outputs) != outputs:
        raise ExportError(f"the recorded classifier rule ({what!r}) returns {len(trace.outputs)} "
                          f"values; the C interface expects {outputs}: update "
                          f"pendjax.atlas.export_c with the rule")
    return trace


def _comment(provenance: dict) -> str:
    lines = [f"{k}: {v}" for k, v in provenance.items() if not isinstance(v, dict)]
    lines += [f"version of {k}: {v}" for k, v in provenance.get("versions", {}).items()]
    return "\n".join(" * " + " ".join(re.sub(r"\?(?=\?)", "? ", line.replace("*/", "* /")).split())
                     for line in lines)


def _c_string(text: str) -> str:
    """A C string literal of `text` (UTF-8; `"`, `\\` and `?` (no trigraph) escaped, any other
    byte outside printable ASCII as a three-digit octal escape)."""
    out = []
    for byte in text.encode():
        char = chr(byte)
        out.append("\\" + char if char in '"\\?' else char if 32 <= byte < 127 else f"\\{byte:03o}")
    return '"' + "".join(out) + '"'


def emit(sweeps: dict[str, tuple[SweepMeta, Data]], provenance: dict,
         prefix: str = "pjx", envelopes: list | None = None) -> tuple[str, str]:
    """(header text, source text) of the C export of `sweeps` (name → (meta, numpy data), in the
    atlas's order), with `provenance` (text and numbers, and `versions`: package → version) in a
    comment and the constant `<prefix>_provenance` (JSON). `prefix`: a C identifier that starts
    every name (`P`: lower case for functions and types, upper case for constants). `envelopes`:
    the sweeps' `envelope_c.EnvelopeSweep`s, in the same order, to export too (None: none)."""
    check_prefix(prefix)
    if not sweeps:
        raise ExportError("no sweep to export")
    p, P = prefix.lower(), prefix.upper()
    names = list(sweeps)
    ids = [identifier(n) for n in names]
    if len(set(ids)) < len(ids):
        raise ExportError(f"sweep names {', '.join(names)} make the same C names {', '.join(ids)}")
    tables, functions = _Tables(p), []
    for k, (meta, data) in enumerate(sweeps.values()):
        sweep = scalar.ScalarSweep(meta, data)
        for what, count in (("keep", 6), ("nan", 6), ("covers", 1)):
            functions.append(_Translation(_record(sweep, what, count), tables, k, p)
                             .function(f"{p}_s{k}_{what}"))
    order = sorted(range(len(names)), key=lambda k: len(sweeps[names[k]][0].varying))
    guard = f"{P}_ATLAS_H"
    info = _comment(provenance)
    labels = ",\n".join(f"    {P}_LABEL_{label.name} = {int(label)}" for label in Label)
    conditions = ",\n".join(f"    {P}_{identifier(c)} = {k}" for k, c in enumerate(CONDITION_NAMES))
    sweep_enum = ",\n".join(f"    {P}_SWEEP_{i} = {k}" for k, i in enumerate(ids))
    modes = ",\n".join(f"    {P}_MODE_{m.upper()} = {k}" for k, m in enumerate(MODES))
    status = ",\n".join(f"    {P}_{s} = {k}" for k, s in enumerate(STATUS))
    header = f"""/* {p}_atlas.h: a pendjax atlas as C99, written by pendjax {__version__} (pendjax.atlas.export_c).
 * Answers as pendjax.lookup.Lookup.assess; the ABI is documented in docs/atlas-format.md
 * ("The C export"). No allocation, no mutable global state; needs <math.h> and <stdint.h>.
{info}
 */
#ifndef {guard}
#define {guard}

#include <stdint.h>

#define {P}_SPEC_SHA256 {_c_string(str(provenance.get("spec_sha256", "")))}
#define {P}_FORMAT_VERSION {int(provenance.get("format_version", 0))}
#define {P}_N_CONDITIONS {len(CONDITION_NAMES)}
#define {P}_N_SWEEPS {len(names)}
#define {P}_SWEEP_AUTO (-1)

/* pendjax.conventions.Label */
typedef enum {p}_label {{
{labels}
}} {p}_label;

/* the condition values, in this order: delta (rad), vx (m/s), slip_f, slip_r, load_shift (1) */
enum {p}_condition {{
{conditions}
}};

/* the sweeps exported, in the atlas's order */
enum {p}_sweep {{
{sweep_enum}
}};

/* Lookup's out_of_range */
typedef enum {p}_out_of_range {{
{modes}
}} {p}_out_of_range;

typedef enum {p}_status {{
{status}
}} {p}_status;

typedef struct {p}_answer {{
    int label;          /* a {p}_label */
    double margin;      /* rad/s: > 0 inside a stable interval, -INFINITY none, NaN UNDECIDED/INVALID */
    double undecided;   /* share (0..1) of the column's grid points left UNDECIDED; NaN where INVALID */
    double error;       /* rad/s: the atlas's bound on |margin error| at the query; NaN: none stored */
    int confident;      /* 1: decided and |margin| > error (Lookup's `confident`), else 0 (flagged) */
    int sweep;          /* the sweep that answered; -1 where none did */
}} {p}_answer;

extern const char {p}_provenance[];          /* the atlas's provenance, JSON */
extern const char *const {p}_sweep_names[{P}_N_SWEEPS];

/* The label, margin and UNDECIDED share of the state (beta_r rad, r rad/s) at the condition
 * (all {P}_N_CONDITIONS values, {p}_condition order) in sweep `sweep` ({P}_SWEEP_AUTO: the
 * first sweep, fewest varying axes first, that holds the query, as Lookup chooses), with
 * Lookup's out_of_range `mode`. Returns {P}_OK, else (the answer INVALID, NaN):
 * {P}_OUT_OF_RANGE (mode {P}_MODE_ERROR and the query outside the sweep: Lookup raises OutOfRange),
 * {P}_NO_SWEEP ({P}_SWEEP_AUTO and no sweep holds the query: name one to clip onto) or
 * {P}_BAD_ARGUMENT (an unknown sweep or mode). Reentrant. */
int {p}_classify(int sweep, double beta_r, double r, const double condition[{P}_N_CONDITIONS],
                 int mode, {p}_answer *answer);
{envelope_c.emit(envelopes, p, P, _double)[0] if envelopes else ""}
#endif
"""
    table = "\n".join(f"    {{{p}_s{k}_keep, {p}_s{k}_nan, {p}_s{k}_covers}}," for k in range(len(names)))
    source = f"""/* {p}_atlas.c: the tables and the classifier of {p}_atlas.h (pendjax.atlas.export_c).
{info}
 */
#include <math.h>
#include <stdint.h>

#include "{p}_atlas.h"

const char {p}_provenance[] = {_c_string(json.dumps(provenance, sort_keys=True))};
const char *const {p}_sweep_names[{P}_N_SWEEPS] = {{{", ".join(_c_string(n) for n in names)}}};

/* Python's bisect.bisect_right: the number of values of a[0..n) <= x (NaN: n) */
static int64_t {p}_bisect_right(const double *a, int64_t n, double x)
{{
    int64_t lo = 0, hi = n;
    while (lo < hi) {{
        const int64_t mid = (lo + hi) / 2;
        if (x < a[mid]) hi = mid; else lo = mid + 1;
    }}
    return lo;
}}

{chr(10).join(tables.lines)}

{chr(10).join(functions)}

typedef void (*{p}_program)(double, double, double, double, double, double, double, double *);

/* per sweep: the rule (out_of_range error or clip), the rule with outside INVALID (nan), covers */
static const {p}_program {p}_programs[{P}_N_SWEEPS][3] = {{
{table}
}};

/* the sweeps in the order of the automatic choice: fewest varying axes, then the atlas's order */
static const int {p}_order[{P}_N_SWEEPS] = {{{", ".join(map(str, order))}}};

int {p}_classify(int sweep, double beta_r, double r, const double condition[{P}_N_CONDITIONS],
                 int mode, {p}_answer *answer)
{{
    const double *c = condition;
    double out[6];
    int k;
    answer->label = {P}_LABEL_INVALID;
    answer->margin = NAN;
    answer->undecided = NAN;
    answer->error = NAN;
    answer->confident = 0;
    answer->sweep = -1;
    if (mode < {P}_MODE_ERROR || mode > {P}_MODE_NAN || sweep < {P}_SWEEP_AUTO || sweep >= {P}_N_SWEEPS)
        return {P}_BAD_ARGUMENT;
    if (sweep == {P}_SWEEP_AUTO && {P}_N_SWEEPS == 1)
        sweep = 0;
    for (k = 0; sweep == {P}_SWEEP_AUTO && k < {P}_N_SWEEPS; ++k) {{
        {p}_programs[{p}_order[k]][2](beta_r, r, c[0], c[1], c[2], c[3], c[4], out);
        if (out[0] != 0.0)
            sweep = {p}_order[k];
    }}
    if (sweep == {P}_SWEEP_AUTO)
        return {P}_NO_SWEEP;
    {p}_programs[sweep][mode == {P}_MODE_NAN](beta_r, r, c[0], c[1], c[2], c[3], c[4], out);
    if (mode == {P}_MODE_ERROR && out[5] == 0.0)
        return {P}_OUT_OF_RANGE;
    answer->label = (int)out[0];
    answer->margin = out[1];
    answer->undecided = out[2];
    answer->error = out[3];
    answer->confident = out[4] != 0.0;
    answer->sweep = sweep;
    return {P}_OK;
}}
"""
    if envelopes:
        source += envelope_c.emit(envelopes, p, P, _double)[1]
    return header, source


PROVENANCE = ("title", "spec_sha256", "format_version", "created", "completed", "pendjax_version")
"""The root attributes of the atlas that the export carries (and every `version_<package>`)."""


def check_prefix(prefix: str) -> None:
    """Raise `ExportError` unless `prefix` is a C identifier (a letter, then letters, digits, _)."""
    if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", prefix):
        raise ExportError(f"prefix {prefix!r} is not a C identifier (a letter, then letters, "
                          f"digits or _)")


def file_names(prefix: str = "pjx") -> tuple[str, str]:
    """The names of the header and the source file of an export with `prefix`."""
    check_prefix(prefix)
    return f"{prefix.lower()}_atlas.h", f"{prefix.lower()}_atlas.c"


def export(path, directory, sweeps=None, prefix: str = "pjx",
           envelope: int | None = None) -> list[pathlib.Path]:
    """Write the C export of the atlas at `path` (the `sweeps` named, in the atlas's order, or
    all) into the existing folder `directory` (`file_names(prefix)`, each written whole or not at
    all); returns their paths. `envelope`: also each node's stable-handling envelope of at most
    this many half-planes (`envelope_c`). Raises `AtlasError` for a file that is no sound atlas,
    `ExportError` for an unknown sweep, a sweep with a parameter axis (not exported: the C
    interface takes the five conditions) or a rule without a C translation."""
    with open_atlas(path) as atlas:
        attrs, order = atlas.attrs, atlas.sweeps
        provenance = {k: attrs[k] for k in PROVENANCE if k in attrs}
        provenance["versions"] = atlas.versions
        unknown = [s for s in sweeps or () if s not in order]
        if unknown:
            raise ExportError(f"no sweep {unknown[0]!r} in {path}; it has {', '.join(order)}")
        chosen = [s for s in order if sweeps is None or s in sweeps]
        for s in chosen:
            paths = [d for d in (*atlas[s].dims, *atlas[s].ties) if is_parameter(d)]
            if paths:
                raise ExportError(f"sweep {s!r} has the parameter axis {paths[0]!r}: the C export "
                                  "answers the five condition axes only; export the other sweeps "
                                  "(--sweep NAME)")
        tables = None if envelope is None else [envelope_c.sweep_table(atlas[s], envelope)
                                                for s in chosen]
    everything = read_sweeps(path)
    provenance = {"atlas": pathlib.Path(path).name, **provenance, "exported_by": __version__,
                  "sweeps": chosen, **({} if envelope is None else {"envelope_k": envelope})}
    texts = emit({s: everything[s] for s in chosen}, provenance, prefix, tables)
    folder = pathlib.Path(directory)
    folder.mkdir(parents=True, exist_ok=True)
    return [atomic_write(folder / name, lambda tmp, t=text: pathlib.Path(tmp).write_text(t))
            for name, text in zip(file_names(prefix), texts)]
