r"""One schema per record type: a table of field specs from which every check is derived.

A :class:`Spec` states one field once: its name as the user writes it (the dotted key of the
task and scenario files), its type, its bounds (open or closed), whether ``None`` is allowed,
its unit, a one-line doc and the input limits that files obey (:mod:`bimanual._codes`). A
:class:`Schema` is the table of one record type. From it come

* the scalar check of the frozen dataclasses (:meth:`Schema.check`, in ``__post_init__``);
* the vectorised check of column data (:meth:`Spec.check_column`, the batch records
  :class:`~bimanual.config.TaskArrays` and :class:`~bimanual.config.CoordinationArrays`;
  :meth:`Spec.rule` and :meth:`Spec.limit_rule`, the texts and bounds of the column-wise
  file validator :mod:`bimanual.io.taskio`);
* the pydantic models of the file formats (:meth:`Schema.model`: scenario TOML files, the
  ``TaskFile`` schema of task JSON), with the same strict types: a string or a boolean is
  never a number.

Messages name the field, e.g. ``damping: must be >= 0, got -1`` (scalar),
``damping[3]: must be >= 0, got -1.0`` (columns) and, in files,
``field 'damping': must be a finite number >= 0, got -1``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._errors import TaskError, did_you_mean

__all__ = ["Spec", "Schema", "REQUIRED", "shown"]


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


#: the file default of a key that files must give
REQUIRED: Any = _Required()
_SAME: Any = object()

_REALS = (int, float, np.integer, np.floating)
_INTS = (int, np.integer)


def shown(value: object, width: int = 40) -> str:
    """``repr(value)`` cut to ``width`` characters (an int too long to print is described)."""
    try:
        text = repr(value)
    except ValueError:  # an int beyond sys.get_int_max_str_digits
        return "a huge integer"
    return text if len(text) <= width else text[:width - 3] + "..."


def _num(v: float) -> str:
    return f"{v:g}"


@dataclass(frozen=True)
class Spec:
    """One field of a record.

    Attributes
    ----------
    attr : str
        The attribute of the record.
    key : str
        The name as the user writes it: the dotted key of the file formats (``paddle.position``,
        ``coordination.margin``); messages name the field by it.
    kind : type or Schema
        ``float``, ``int``, ``bool`` or ``str`` (``choices`` for a set of names), or the
        :class:`Schema` of a nested record.
    doc, unit : str
        One line of documentation and the unit (``m``, ``m/step``, ``1/step``, ``""``).
    lo, hi : float, optional
        Bounds; ``lo_open``/``hi_open`` make them strict.
    optional : bool
        ``None`` is allowed (a missing bound, the full horizon).
    choices : tuple of str
        The allowed names of a ``str`` field.
    limit : (float or None, float or None), optional
        The input limits of files (docs/limits.md); the library constructors do not apply
        them.
    default, file_default
        The dataclass default and the default of the file formats (:data:`REQUIRED`: the
        key must be given; by default the same as ``default``).
    qualified : bool
        Messages read ``<Record>.<attr> must ...`` (fields of the library only) instead of
        ``<key>: must ...``.
    hi_of : str, optional
        The upper bound is the field ``hi_of`` minus one (``attention_dims <= horizon - 1``).
    record_type : type, optional
        The class of a nested record (``kind`` is its :class:`Schema`).
    """

    attr: str
    key: str
    kind: Any
    doc: str
    unit: str = ""
    lo: float | None = None
    lo_open: bool = False
    hi: float | None = None
    hi_open: bool = False
    optional: bool = False
    choices: tuple[str, ...] = ()
    limit: tuple[float | None, float | None] | None = None
    default: Any = REQUIRED
    file_default: Any = _SAME
    qualified: bool = False
    hi_of: str | None = None
    record_type: type | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "_plain", _plain_check(self))

    # ------------------------------------------------------------ texts

    def bounds(self, hi: float | None = None) -> str:
        """The bounds in words: ``>= 0``, ``> 0``, ``in [0, 1]``, ``in 2..5000``."""
        hi = self.hi if hi is None else hi
        lo = self.lo
        if self.kind is int:
            if lo is not None and hi is not None:
                return f"in {int(lo)}..{int(hi)}"
            return f">= {int(lo)}" if lo is not None else (f"<= {int(hi)}" if hi is not None
                                                          else "")
        if lo is not None and hi is not None:
            return (f"in {'(' if self.lo_open else '['}{_num(lo)}, {_num(hi)}"
                    f"{')' if self.hi_open else ']'}")
        if lo is not None:
            return f"{'>' if self.lo_open else '>='} {_num(lo)}"
        if hi is not None:
            return f"{'<' if self.hi_open else '<='} {_num(hi)}"
        return ""

    def rule(self, hi: float | None = None, *, null: bool | None = None) -> str:
        """What the field must be, e.g. ``must be a finite number >= 0`` (the words of the
        file formats; ``null``: say ``null or`` for an optional field, default: it is)."""
        if self.choices:
            body = _choices(self.choices)
        elif self.kind is bool:
            body = "True or False"
        elif self.kind is str:
            body = "a string"
        else:
            b = self.bounds(hi)
            body = ("an integer" if self.kind is int else "a finite number") + (
                f" {b}" if b else "")
        if self.optional if null is None else null:
            body = f"null or {body}"
        return f"must be {body}"

    def limit_rule(self) -> str:
        """The input limit in words, e.g. ``must be within ±100000 (the input limit)``."""
        lo, hi = self.limit or (None, None)
        if lo is not None and hi is not None and lo == -hi:
            return f"must be within ±{_num(hi)} (the input limit)"
        if lo is not None and hi is not None:
            return f"must be in {_num(lo)}..{_num(hi)} (the input limits)"
        if hi is not None:
            if self.kind is int:
                return f"must be <= {int(hi)} (the input limit)"
            return f"must be <= {_num(hi)} (the input limit)"
        return f"must be >= {_num(lo)} (the input limit)" if lo is not None else ""

    # ------------------------------------------------------------ checks

    def check(self, value: Any, name: str | None = None, *, record: str | None = None,
              hi: float | None = None) -> Any:
        """``value`` if it obeys the field's rule (``bool(value)`` for a boolean), else the
        :class:`TaskError` naming ``name`` (default :attr:`key`); ``hi`` replaces a bound
        that depends on another field (``attention_dims <= horizon - 1``)."""
        if value is None and self.optional:
            return None
        who, where = (self.attr, record) if self.qualified else (name or self.key, None)
        detail = self._problem(value, hi)
        if detail is not None:
            raise TaskError(who, detail, record=where)
        return bool(value) if self.kind is bool else value

    def _problem(self, value: Any, hi: float | None) -> str | None:
        if self.choices:
            if isinstance(value, str) and value in self.choices:
                return None
            return f"{self.rule(null=False)}, got {shown(value)}"
        if self.kind is bool:
            return None if isinstance(value, (bool, np.bool_)) else (
                f"must be True or False, got {shown(value)}")
        if self.kind is str:
            return None if isinstance(value, str) else (
                f"must be a string, got {type(value).__name__}")
        if self.kind is int:
            ok = not isinstance(value, bool) and isinstance(value, _INTS)
            return None if ok and self._within(value, hi) else (
                f"{self.rule(hi, null=self.optional)}, got {shown(int(value) if ok else value)}")
        if isinstance(value, bool) or not isinstance(value, _REALS):
            return f"must be a number, got {type(value).__name__}"
        try:
            v = float(value)
        except OverflowError:  # an int beyond the float range, e.g. 10**400
            v = math.inf
        if not math.isfinite(v):
            return f"must be a finite number, got {shown(value)}"
        if not self._within(v, hi):
            return f"must be {self.bounds(hi)}, got {shown(value)}"
        return None

    def file_problem(self, value: Any) -> str:
        """What is wrong with ``value`` for this field in a file, in the words of the file
        formats: the rule (``must be a finite number > 0, got -1``), else the input limit
        (``must be <= 100000 (the input limit), got 10**6``)."""
        if isinstance(self.kind, Schema):
            return f"must be a table of keys ({', '.join(self.kind.keys())}), got {shown(value)}"
        if self.choices and isinstance(value, str) and value not in self.choices:
            return (f"{self.rule(null=False)}, got {shown(value)}"
                    f"{did_you_mean(value, self.choices)}")
        if self.kind is bool and not isinstance(value, (bool, np.bool_)):
            return f"must be true or false, got {shown(value)}"  # as TOML and JSON write them
        numeric = self.kind in (int, float) and not self.choices
        if numeric and (isinstance(value, bool) or not isinstance(value, _REALS)):
            return f"{self.rule(null=False)}, got {shown(value)}"  # the value, not its type
        detail = self._problem(value, None)
        if detail is not None:
            return detail
        lo, hi = self.limit or (None, None)
        if isinstance(value, _REALS) and not isinstance(value, bool) and (
                (lo is not None and value < lo) or (hi is not None and value > hi)):
            return f"{self.limit_rule()}, got {shown(value)}"
        return f"is not valid, got {shown(value)}"

    def _within(self, v: Any, hi: float | None = None) -> bool:
        hi = self.hi if hi is None else hi
        if self.lo is not None and (v <= self.lo if self.lo_open else v < self.lo):
            return False
        return not (hi is not None and (v >= hi if self.hi_open else v > hi))

    def outside(self, values: np.ndarray) -> np.ndarray:
        """Elementwise: finite ``values`` that break the bounds (NaN counts as inside)."""
        with np.errstate(invalid="ignore"):
            bad = np.zeros(np.shape(values), bool)
            if self.lo is not None:
                bad |= (values <= self.lo) if self.lo_open else (values < self.lo)
            if self.hi is not None:
                bad |= (values >= self.hi) if self.hi_open else (values > self.hi)
        return bad

    def beyond_limit(self, values: np.ndarray) -> np.ndarray:
        """Elementwise: ``values`` outside the input limits (NaN counts as inside)."""
        lo, hi = self.limit or (None, None)
        with np.errstate(invalid="ignore"):
            bad = np.zeros(np.shape(values), bool)
            if lo is not None:
                bad |= values < lo
            if hi is not None:
                bad |= values > hi
        return bad

    def check_column(self, a: np.ndarray, name: str | None = None) -> None:
        """The vectorised check of a float column: :class:`TaskError` naming ``name[i]`` (default
        :attr:`attr`) for the first bad entry ``i`` (``inf`` allowed in an optional field, where
        it stands for none)."""
        name = name or self.attr
        bad = np.isnan(a) if self.optional else ~np.isfinite(a)
        if bad.any():
            i = int(np.argmax(bad))
            raise TaskError(f"{name}[{i}]", f"must be a finite number, got {a[i]!r}")
        bad = self.outside(a)
        if self.optional:
            bad &= ~np.isposinf(a)
        if bad.any():
            i = int(np.argmax(bad))
            raise TaskError(f"{name}[{i}]", f"must be {self.bounds()}, got {float(a[i])!r}")

    # ------------------------------------------------------------ pydantic

    def annotation(self, limits: bool) -> Any:
        """The pydantic type of the field in a file (strict: no strings or booleans as
        numbers), with the input limits when ``limits``."""
        from typing import Annotated, Literal

        from pydantic import Field

        if isinstance(self.kind, Schema):
            return self.kind.model(limits=limits)
        if self.choices:
            t: Any = Literal[self.choices]  # type: ignore[valid-type]
        elif self.kind in (bool, str):
            t = self.kind
        else:
            kw: dict[str, Any] = {}
            lo, lo_open, hi, hi_open = self.lo, self.lo_open, self.hi, self.hi_open
            if limits and self.limit is not None:
                llo, lhi = self.limit
                if llo is not None and (lo is None or llo > lo):
                    lo, lo_open = llo, False
                if lhi is not None and (hi is None or lhi < hi):
                    hi, hi_open = lhi, False
            if lo is not None:
                kw["gt" if lo_open else "ge"] = int(lo) if self.kind is int else lo
            if hi is not None:
                kw["lt" if hi_open else "le"] = int(hi) if self.kind is int else hi
            if self.kind is float:
                kw["allow_inf_nan"] = False
            t = Annotated[self.kind, Field(strict=True, **kw)]
        return t | None if self.optional else t

    @property
    def in_files(self) -> Any:
        """The default of the file formats (:data:`REQUIRED` when the key must be given)."""
        return self.default if self.file_default is _SAME else self.file_default


def _plain_check(s: Spec) -> Callable[[Any], bool]:
    """A quick test that accepts the common values of a field (a float, an int, a name) as
    :meth:`Spec.check` would; anything else goes through :meth:`Spec.check` (which names the
    problem). Checking records is on the path of every task built."""
    if isinstance(s.kind, Schema) or s.hi_of is not None:
        return lambda v: False
    if s.choices:
        names = frozenset(s.choices)
        return lambda v: type(v) is str and v in names
    if s.kind in (bool, str):
        kind = s.kind
        return lambda v: type(v) is kind
    lo = -math.inf if s.lo is None else s.lo
    hi = math.inf if s.hi is None else s.hi
    kind = s.kind
    if s.lo_open or s.hi_open:
        return lambda v: False  # rare (the tolerance): the full check
    if kind is int:
        return lambda v: type(v) is int and lo <= v <= hi
    # a finite float within [lo, hi]: NaN fails every comparison, inf fails v - v == 0
    return lambda v: type(v) is float and lo <= v <= hi and v - v == 0.0


def _choices(names: tuple[str, ...]) -> str:
    if len(names) <= 3:
        quoted = [f"'{n}'" for n in names]
        return " or ".join([", ".join(quoted[:-1]), quoted[-1]]) if len(names) > 1 else quoted[0]
    return "one of " + ", ".join(names)


@dataclass(frozen=True)
class Schema:
    """The fields of one record type, in the order they are checked and reported.

    ``rules`` are the checks across fields, ``rule(values, name) -> None`` raising the
    :class:`TaskError`; ``values`` maps each :attr:`Spec.attr` to its checked value and
    ``name(attr)`` gives the field's name in messages.
    """

    record: str
    specs: tuple[Spec, ...]
    rules: tuple[Callable[[dict[str, Any], Callable[[str], str]], None], ...] = ()
    _by_attr: dict[str, Spec] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        self._by_attr.update((s.attr, s) for s in self.specs)
        object.__setattr__(self, "_plain", tuple(
            (s.attr, s._plain, s.optional, s) for s in self.specs))  # type: ignore[attr-defined]

    def __getitem__(self, attr: str) -> Spec:
        return self._by_attr[attr]

    def __iter__(self) -> Iterator[Spec]:
        return iter(self.specs)

    def by_key(self, key: str) -> Spec:
        """The spec whose :attr:`Spec.key` is ``key``."""
        return next(s for s in self.specs if s.key == key)

    def lookup(self, dotted: str) -> Spec | None:
        """The spec of a dotted key of the file formats (``left.damping`` reaches into the
        nested record's schema), or None."""
        for s in self.specs:
            if s.key == dotted:
                return s
            if isinstance(s.kind, Schema) and dotted.startswith(s.key + "."):
                return s.kind.lookup(dotted[len(s.key) + 1:])
        return None

    def keys(self) -> list[str]:
        """Every key of the file formats, dotted, with the tables that hold them
        (``left``, ``left.damping``, ``coordination``, ``coordination.margin``, ...)."""
        out: list[str] = []
        for s in self.specs:
            head, dot, _ = s.key.partition(".")
            if dot and head not in out:
                out.append(head)
            if isinstance(s.kind, Schema):
                out.append(s.key)
                out += [f"{s.key}.{k}" for k in s.kind.keys()]
            else:
                out.append(s.key)
        return out

    def check(self, obj: Any, prefix: str = "") -> dict[str, Any]:
        """Check every field of ``obj`` (names prefixed with ``prefix``, e.g. ``left.``) and
        the rules across fields; store booleans as ``bool``; return the values by attribute."""
        values: dict[str, Any] = {}
        for attr, plain, optional, s in self._plain:  # type: ignore[attr-defined]
            v = getattr(obj, attr)
            if plain(v) or (v is None and optional):
                values[attr] = v
                continue
            if isinstance(s.kind, Schema):
                cls = s.record_type
                if cls is not None and not isinstance(v, cls):
                    raise TypeError(f"{self.record}.{s.attr} must be a {cls.__name__}, got "
                                    f"{type(v).__name__}")
                s.kind.check(v, prefix=f"{prefix}{s.key}.")
            else:
                hi = None if s.hi_of is None else values[s.hi_of] - 1
                c = s.check(v, prefix + s.key, record=self.record, hi=hi)
                if c is not v:
                    object.__setattr__(obj, s.attr, c)
            values[s.attr] = getattr(obj, s.attr)
        for rule in self.rules:
            rule(values, lambda attr: prefix + self[attr].key)
        return values

    def from_model(self, model: Any) -> dict[str, Any]:
        """The record's keyword arguments from a validated :meth:`model` instance."""
        out: dict[str, Any] = {}
        for s in self.specs:
            v = model
            for part in s.key.split("."):
                v = getattr(v, part)
            if isinstance(s.kind, Schema) and s.record_type is not None:
                v = s.record_type(**s.kind.from_model(v))
            out[s.attr] = v
        return out

    def model(self, limits: bool = True, name: str | None = None) -> Any:
        """The pydantic model of the record in a file: keys are the dotted :attr:`Spec.key`
        (nested tables), unknown keys are refused, types are strict; with ``limits`` the input
        limits apply. Built once per ``(schema, limits)``."""
        key = (id(self), limits)
        if key not in _MODELS:
            _MODELS[key] = _build_model(self, limits, name or self.record)
        return _MODELS[key]


_MODELS: dict[tuple[int, bool], Any] = {}


def _build_model(schema: Schema, limits: bool, name: str) -> Any:
    from pydantic import BaseModel, ConfigDict, create_model, field_validator

    class Strict(BaseModel):
        model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

    groups: dict[str, list[Spec]] = {}
    for s in schema.specs:
        groups.setdefault(s.key.partition(".")[0], []).append(s)

    def fields(specs: list[Spec], depth: int) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for s in specs:
            d = s.in_files
            if isinstance(s.kind, Schema):
                model = s.kind.model(limits=limits)
                out[s.key.split(".")[depth]] = (model, ... if d is REQUIRED else model())
            else:
                out[s.key.split(".")[depth]] = (s.annotation(limits),
                                                ... if d is REQUIRED else d)
        return out

    top: dict[str, Any] = {}
    for head, specs in groups.items():
        if len(specs) == 1 and "." not in specs[0].key:
            top.update(fields(specs, 0))
            continue
        sub = create_model(f"{name}_{head}", __base__=Strict, **fields(specs, 1))
        top[head] = (sub, ... if any(s.in_files is REQUIRED for s in specs) else sub())
    validators: dict[str, Any] = {}
    for s in schema.specs:
        if s.hi_of is not None and "." not in s.key:
            def _upper(cls, v, info, _of=schema[s.hi_of].key):  # noqa: ANN001
                n = info.data.get(_of)
                if v is not None and n is not None and v > n - 1:
                    raise ValueError(f"must be an integer in 1..{n - 1} ({_of} - 1) or omitted")
                return v

            validators[f"_upper_{s.key}"] = field_validator(s.key)(_upper)
    return create_model(name, __base__=Strict, __validators__=validators, **top)


#: pydantic's error types in the words of the file formats
_WORDS = {"int_type": "must be an integer", "int_from_float": "must be an integer",
          "int_parsing": "must be an integer", "float_type": "must be a number",
          "float_parsing": "must be a number", "finite_number": "must be a finite number",
          "bool_type": "must be true or false", "bool_parsing": "must be true or false",
          "string_type": "must be a string", "list_type": "must be a list",
          "dict_type": "must be a table", "model_type": "must be a table",
          "model_attributes_type": "must be a table"}
_BOUNDS = {"greater_than_equal": ("ge", ">="), "greater_than": ("gt", ">"),
           "less_than_equal": ("le", "<="), "less_than": ("lt", "<")}


def file_words(error: Mapping[str, Any]) -> str:
    """One pydantic error of a file (an item of ``ValidationError.errors()``) in the words of
    the file formats, with the value: ``must be an integer, got 4.5``, ``must be >= 1, got 0``.
    The keys it names are the caller's (``loc``); missing and unknown keys are the caller's
    too (they name the key, not a value)."""
    kind = str(error.get("type", ""))
    ctx = error.get("ctx") or {}
    if kind in _WORDS:
        text = _WORDS[kind]
    elif kind in _BOUNDS:
        name, op = _BOUNDS[kind]
        text = f"must be {op} {shown(ctx.get(name))}"
    elif kind == "too_short":
        n = ctx.get("min_length", 1)
        text = "must not be empty" if n == 1 else f"must hold at least {n} values"
    elif kind == "literal_error":
        text = f"must be {ctx.get('expected')}"
    else:
        text = str(error.get("msg", "is not valid")).replace("Value error, ", "")
        text = text[:1].lower() + text[1:]
    value = error.get("input")
    if "input" in error and not isinstance(value, Mapping):
        text = f"{text}, got {shown(value)}"
    return text
