"""The classifier's single-query path: one query of Python numbers through the same rule as the
array paths (`pendjax.atlas.rule.classify`), so that it costs microseconds.

The rule is run once per sweep and set of given arguments over `_Trace`, a namespace whose values
record every operation (`_Value`): the record is a straight-line Python function of the query's
floats (a where is a conditional expression, the cell search a bisection, the simplex a sort,
the blend the node rows as tuples), compiled once and then called per query. It performs the
rule's float64 operations in the rule's order, so the answers are the array paths' bit for bit
(tests/test_lookup.py, tests/test_classifier_intervals_undecided.py check it).
"""

from __future__ import annotations

import math
import threading
from bisect import bisect_right
from operator import is_not

from ..conventions import CONDITION_NAMES, Label
from . import interp, rule
from .layout import Data, SweepMeta

_LABELS = {int(label): label for label in Label}
_POSITION = {name: k for k, name in enumerate(CONDITION_NAMES)}
_OMITTED = (None,) * len(CONDITION_NAMES)
_MODES = interp.OUT_OF_RANGE


class ScalarSweep:
    """One sweep's surfaces prepared for single queries (`answer`).

    **Arguments:** `meta`, `data`: a sweep as `pendjax.atlas.layout.load` gives it (numpy data).
    """

    def __init__(self, meta: SweepMeta, data: Data):
        self.meta = meta
        self._data = Data(axes=meta.axes, beta_r=meta.beta_r, cells=(None,) * len(meta.axes),
                          rows=[tuple(column) for column in data.rows.tolist()],
                          error=tuple(data.error.tolist()),
                          widths=tuple(tuple(w.tolist()) for w in data.widths))
        self._programs: dict = {}
        self._lock = threading.Lock()
        nominal = dict(meta.nominal)
        self._nominal = tuple((_POSITION[d], d, nominal[d]) for d in meta.varying)

    def _program(self, key: tuple):
        """The compiled rule for `key` = (mask of the given arguments, what): "nan", "keep"
        (`rule.classify` with or without outside queries INVALID) or "covers"; a function of
        (β_r, r, the five condition values)."""
        with self._lock:
            if key not in self._programs:
                self._programs[key] = self._compile(*key)
            return self._programs[key]

    def _compile(self, mask: tuple, what: str):
        return self.record(mask, what).function()

    def record(self, mask: tuple, what: str) -> _Trace:
        """The rule recorded for `_program`'s key (`mask`, `what`), its outputs set (the C export
        of `pendjax.atlas.export_c` translates this record)."""
        meta = self.meta
        plan = interp._plan(meta, mask)  # ValueError for an omitted varying axis
        trace = _Trace()
        beta_r, r = trace.argument("beta_r"), trace.argument("r")
        values = [trace.argument(f"x{k}") for k in range(len(CONDITION_NAMES))]
        xs = [values[_POSITION[d]] for d in meta.varying]
        checks = [(values[_POSITION[name]], *rest) for name, *rest in plan]
        if what == "covers":
            out = (rule.inside(trace, meta, beta_r, r, xs, checks)
                   | trace.logical_not(rule.finite(trace, beta_r, r, xs, checks)),)
        else:
            out = rule.classify(trace, meta, self._data, beta_r, r, xs, checks, what == "nan")
        trace.outputs = out
        return trace

    def answer(self, beta_r, r, values: tuple, out_of_range: str) -> tuple:
        """(label, margin, undecided share, error, confident, ok) of one query, as
        `interp.evaluate` gives them (the label a `Label`).

        `beta_r` (rad), `r` (rad/s), `values`: the five condition arguments in `CONDITION_NAMES`
        order (None: omitted); all given values are Python numbers (the caller checked). `ok` is
        false where a finite query lies outside the sweep's axes (the caller raises there with
        `out_of_range="error"`). Raises `ValueError` where the sweep varies an omitted axis.
        """
        if out_of_range not in _MODES:
            interp.check_out_of_range(out_of_range)
        key = tuple(map(is_not, values, _OMITTED)), "nan" if out_of_range == "nan" else "keep"
        program = self._programs.get(key) or self._program(key)
        label, *answer = program(beta_r, r, *values)
        return _LABELS[label], *answer

    def fill(self, values: tuple) -> tuple[tuple, tuple[str, ...]]:
        """(`values` with each omitted axis that the sweep varies at its nominal value, those
        axes), as `choice.fill_nominal`."""
        missing = [(k, d, v) for k, d, v in self._nominal if values[k] is None]
        if not missing:
            return values, ()
        filled = list(values)
        for k, _, v in missing:
            filled[k] = v
        return tuple(filled), tuple(d for _, d, _ in missing)

    def covers(self, beta_r, r, values: tuple) -> bool:
        """Whether one query (arguments as `answer`'s) lies inside the sweep's axes, or has a
        NaN or infinite value (INVALID in any sweep). Raises `ValueError` where the sweep varies
        an omitted axis."""
        key = tuple(map(is_not, values, _OMITTED)), "covers"
        return (self._programs.get(key) or self._program(key))(beta_r, r, *values)[0]


# -- the trace -------------------------------------------------------------------------------------


class _Value:
    """A value of the traced query: a local variable of the function being recorded (`_Trace`).
    Arithmetic, comparisons, `&` and `|` record the operation; truth is refused (the rule must
    not branch on a query's values)."""

    __slots__ = ("name", "trace")

    def __init__(self, name: str, trace: _Trace):
        self.name, self.trace = name, trace

    def __neg__(self):
        return self.trace.emit(f"-{self.name}")

    def __bool__(self):
        raise TypeError("the classifier rule branched on a traced value")


def _operator(symbol: str):
    def forward(a, b):
        return a.trace.emit(f"{a.name} {symbol} {a.trace.term(b)}")

    def backward(a, b):
        return a.trace.emit(f"{a.trace.term(b)} {symbol} {a.name}")

    return forward, backward


for _symbol, _name in (("+", "add"), ("-", "sub"), ("*", "mul"), ("/", "truediv"), ("&", "and"),
                       ("|", "or")):
    _forward, _backward = _operator(_symbol)
    setattr(_Value, f"__{_name}__", _forward)
    setattr(_Value, f"__r{_name}__", _backward)
for _symbol, _name in (("<", "lt"), ("<=", "le"), (">", "gt"), (">=", "ge")):
    setattr(_Value, f"__{_name}__", _operator(_symbol)[0])  # a reflected one is the mirror


class _Trace:
    """The `xp` of `rule.classify` that records the rule for one query as Python source: each
    operation one assignment, constants (the sweep's axes, its field-major rows as tuples, ±inf)
    as globals, `outputs` the values returned; `source` writes the record, `function` compiles
    it."""

    inf, nan = math.inf, math.nan

    def __init__(self):
        self.lines: list[str] = []
        self.arguments: list[str] = []
        self.constants: dict = {"_bisect": bisect_right}
        self._names: dict[int, str] = {}
        self.outputs: tuple = ()

    def argument(self, name: str) -> _Value:
        self.arguments.append(name)
        return _Value(name, self)

    def term(self, x) -> str:
        """`x` in the source: a traced value's name, a finite number's exact literal, or a
        global holding any other constant."""
        if isinstance(x, _Value):
            return x.name
        if type(x) in (bool, int):
            return repr(x)
        if isinstance(x, float) and math.isfinite(x):
            return repr(float(x))  # reads back as the same float (np.float64 too)
        if id(x) not in self._names:
            self._names[id(x)] = name = f"c{len(self.constants)}"
            self.constants[name] = x  # held: the id stays its own
        return self._names[id(x)]

    def emit(self, expression: str) -> _Value:
        """A new local holding `expression`."""
        name = f"v{len(self.lines)}"
        self.lines.append(f"    {name} = {expression}")
        return _Value(name, self)

    def source(self) -> str:
        """The record as the Python source of `program(arguments)`, returning `outputs`."""
        return (f"def program({', '.join(self.arguments)}):\n" + "\n".join(self.lines)
                + f"\n    return ({', '.join(self.term(x) for x in self.outputs)},)\n")

    def function(self):
        """The recorded rule as a function of the arguments, returning `outputs`."""
        scope = dict(self.constants)
        exec(compile(self.source(), "<pendjax.atlas.scalar>", "exec"), scope)  # noqa: S102
        return scope["program"]

    # the namespace of `rule.classify`

    def isfinite(self, x):
        return self.emit(f"{self.term(x)} - {self.term(x)} == 0.0")  # inf − inf, NaN: NaN

    def where(self, condition, yes, no):
        return self.emit(f"{self.term(yes)} if {self.term(condition)} else {self.term(no)}")

    def minimum(self, a, b):  # Python's min(a, b)
        a, b = self.term(a), self.term(b)
        return self.emit(f"{b} if {b} < {a} else {a}")

    def maximum(self, a, b):  # Python's max(a, b)
        a, b = self.term(a), self.term(b)
        return self.emit(f"{b} if {b} > {a} else {a}")

    def logical_not(self, x):
        return self.emit(f"not {self.term(x)}")

    def abs(self, x):
        return self.emit(f"abs({self.term(x)})")

    def clip(self, x, lo, hi):  # NaN stays NaN, as numpy's clip
        x, lo, hi = self.term(x), self.term(lo), self.term(hi)
        return self.emit(f"{lo} if {x} < {lo} else {hi} if {x} > {hi} else {x}")

    def take(self, values, index):
        return self.emit(f"{self.term(values)}[{self.term(index)}]")

    def cell(self, axis, a, xc, inv_step, table=None):
        """The cell of `rule`'s cell search, by bisection (the last node, NaN: the last cell)."""
        i = self.emit(f"_bisect({self.term(axis)}, {self.term(xc)}) - 1")
        return self.where(i > len(axis) - 2, len(axis) - 2, i)

    def rounded(self, product, query):
        return product  # Python rounds every product on its own

    def locate(self, *args):
        return rule.locate(self, *args)

    def simplex(self, corner, ts: list, strides: tuple):
        return rule.sorted_simplex(self, corner, ts, strides)

    def blend(self, columns, nodes: list, weights: list, query, zero=()) -> list:
        return rule.blend(self, columns, nodes, weights, query, zero)
