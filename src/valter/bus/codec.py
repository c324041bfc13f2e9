"""Versioned JSON payloads: one definition per schema gives the builder, the validator
and the JSON Schema (for MCAP channels that Foxglove opens).

A payload type is a frozen dataclass deriving from :class:`Payload` with a ``SCHEMA``
name such as ``"valter.sensor.ultrasound/1"`` (the number after the slash is the
version; any incompatible change makes a new name). Each field declares its kind with
:func:`spec`. Building an instance validates it, so a producer cannot publish a payload
its consumers would refuse; :func:`decode` turns received bytes into the typed payload
or raises :class:`SchemaError` naming the field, the value and what is allowed.

Encoded form: a UTF-8 JSON object, ``{"schema": SCHEMA, <fields>}``, no NaN or infinity,
no unknown fields. protocols/zenoh.md documents every schema.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Self, TypeVar

_REGISTRY: dict[str, type[Payload]] = {}
_COUNT_NAME = re.compile(r"[a-z][a-z0-9_]{0,39}").fullmatch


class SchemaError(ValueError):
    """A payload does not match its schema.

    ``schema`` is the schema name (or ``"?"`` when unknown), ``field`` the dotted path of
    the offending field (``""`` for the whole payload), ``value`` what was found and
    ``allowed`` a description of what is allowed.
    """

    def __init__(self, schema: str, field: str, value: Any, allowed: str) -> None:
        self.schema, self.field, self.value, self.allowed = schema, field, value, allowed
        where = f"field {field!r}" if field else "payload"
        shown = repr(value)
        if len(shown) > 80:
            shown = shown[:77] + "..."
        super().__init__(f"{schema}: {where} is {shown}; allowed: {allowed}")


@dataclass(frozen=True)
class Num:
    """A finite number in [lo, hi] (``integer`` for JSON integers); ``unit`` is documentation."""

    lo: float = -math.inf
    hi: float = math.inf
    integer: bool = False
    unit: str = ""

    def describe(self) -> str:
        what = "integer" if self.integer else "finite number"
        return f"{what} in [{self.lo:g}, {self.hi:g}]" + (f" {self.unit}" if self.unit else "")

    def check(self, value: Any) -> int | float | None:
        return self.checker()(value)

    def checker(self) -> Callable[[Any], int | float | None]:
        lo, hi, isfinite = self.lo, self.hi, math.isfinite
        if self.integer:

            def check_integer(value: Any) -> int | None:
                if value.__class__ is bool or not isinstance(value, int):
                    return None
                return value if lo <= value <= hi else None

            return check_integer

        def check_number(value: Any) -> float | None:
            cls = value.__class__
            if cls is not float and (cls is bool or not isinstance(value, int | float)):
                return None
            return float(value) if lo <= value <= hi and isfinite(value) else None

        return check_number

    def json_schema(self) -> dict[str, Any]:
        out: dict[str, Any] = {"type": "integer" if self.integer else "number"}
        if math.isfinite(self.lo):
            out["minimum"] = self.lo
        if math.isfinite(self.hi):
            out["maximum"] = self.hi
        return out


@dataclass(frozen=True)
class Vec:
    """A fixed-length list of finite numbers, each in [lo, hi]; decoded as a tuple of floats."""

    length: int
    lo: float = -math.inf
    hi: float = math.inf
    unit: str = ""

    def describe(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return f"list of {self.length} finite numbers in [{self.lo:g}, {self.hi:g}]{unit}"

    def check(self, value: Any) -> tuple[float, ...] | None:
        return self.checker()(value)

    def checker(self) -> Callable[[Any], tuple[float, ...] | None]:
        item, length = Num(self.lo, self.hi).checker(), self.length

        def check_vector(value: Any) -> tuple[float, ...] | None:
            if not isinstance(value, list | tuple) or len(value) != length:
                return None
            out = tuple(map(item, value))
            return None if None in out else out  # type: ignore[return-value]

        return check_vector

    def json_schema(self) -> dict[str, Any]:
        return {
            "type": "array",
            "items": Num(self.lo, self.hi).json_schema(),
            "minItems": self.length,
            "maxItems": self.length,
        }


@dataclass(frozen=True)
class Text:
    """A string matching ``pattern`` (full match) or one of ``choices``."""

    pattern: str = r".{0,200}"
    choices: tuple[str, ...] = ()

    def describe(self) -> str:
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        return f"a string matching {self.pattern!r}"

    def check(self, value: Any) -> str | None:
        return self.checker()(value)

    def checker(self) -> Callable[[Any], str | None]:
        if self.choices:
            choices = frozenset(self.choices)

            def check_choice(value: Any) -> str | None:
                return value if isinstance(value, str) and value in choices else None

            return check_choice
        fullmatch = re.compile(self.pattern).fullmatch

        def check_text(value: Any) -> str | None:
            return value if isinstance(value, str) and fullmatch(value) else None

        return check_text

    def json_schema(self) -> dict[str, Any]:
        if self.choices:
            return {"type": "string", "enum": list(self.choices)}
        return {"type": "string", "pattern": f"^(?:{self.pattern})$"}


@dataclass(frozen=True)
class Flag:
    """A JSON boolean."""

    def describe(self) -> str:
        return "true or false"

    def check(self, value: Any) -> bool | None:
        return value if isinstance(value, bool) else None

    def checker(self) -> Callable[[Any], bool | None]:
        return self.check

    def json_schema(self) -> dict[str, Any]:
        return {"type": "boolean"}


@dataclass(frozen=True)
class Words:
    """A list of at most ``max_items`` strings, each matching ``pattern``; a tuple in Python."""

    pattern: str = r"[a-z][a-z0-9_]{0,39}"
    max_items: int = 32

    def describe(self) -> str:
        return f"list of at most {self.max_items} strings matching {self.pattern!r}"

    def check(self, value: Any) -> tuple[str, ...] | None:
        return self.checker()(value)

    def checker(self) -> Callable[[Any], tuple[str, ...] | None]:
        fullmatch, max_items = re.compile(self.pattern).fullmatch, self.max_items

        def check_words(value: Any) -> tuple[str, ...] | None:
            if not isinstance(value, list | tuple) or len(value) > max_items:
                return None
            if not all(isinstance(v, str) and fullmatch(v) for v in value):
                return None
            return tuple(value)

        return check_words

    def json_schema(self) -> dict[str, Any]:
        return {
            "type": "array",
            "items": {"type": "string", "pattern": f"^(?:{self.pattern})$"},
            "maxItems": self.max_items,
        }


@dataclass(frozen=True)
class Counts:
    """An object mapping names (``[a-z][a-z0-9_]*``) to non-negative integers."""

    def describe(self) -> str:
        return "object of name -> non-negative integer"

    def check(self, value: Any) -> dict[str, int] | None:
        if not isinstance(value, Mapping):
            return None
        for k, v in value.items():
            if not (isinstance(k, str) and _COUNT_NAME(k)):
                return None
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                return None
        return dict(value)

    def checker(self) -> Callable[[Any], dict[str, int] | None]:
        return self.check

    def json_schema(self) -> dict[str, Any]:
        return {"type": "object", "additionalProperties": {"type": "integer", "minimum": 0}}


@dataclass(frozen=True)
class Nested:
    """A JSON object holding the fields of the dataclass ``cls`` (a :class:`Record`)."""

    cls: type[Record]

    def describe(self) -> str:
        return f"object with fields {', '.join(f.name for f in dataclasses.fields(self.cls))}"

    def json_schema(self) -> dict[str, Any]:
        return self.cls.object_schema()


Kind = Num | Vec | Text | Flag | Words | Counts | Nested


def spec(kind: Kind, doc: str, *, nullable: bool = False) -> Any:
    """Declare a payload field of ``kind``, documented by ``doc``; ``nullable`` allows null."""
    return dataclasses.field(metadata={"kind": kind, "doc": doc, "nullable": nullable})


R = TypeVar("R", bound="Record")


class Record:
    """Base of validated frozen dataclasses whose fields are declared with :func:`spec`."""

    SCHEMA: ClassVar[str] = "?"

    def __post_init__(self) -> None:
        schema, setattr_ = self.SCHEMA, object.__setattr__
        for plan in _plan(type(self)):
            value = getattr(self, plan.name)
            checked = plan.check(value) if value is not None else None
            if checked is None and (value is not None or not plan.nullable):
                raise plan.error(schema, value)
            if checked is not value:
                setattr_(self, plan.name, checked)
        self.check_consistency()

    def check_consistency(self) -> None:
        """Cross-field rules; raise :class:`SchemaError`. Subclasses override where needed."""

    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready mapping of the fields (tuples become lists)."""
        out: dict[str, Any] = {}
        for plan in _plan(type(self)):
            value = getattr(self, plan.name)
            if isinstance(value, Record):
                value = value.to_dict()
            elif isinstance(value, tuple):
                value = list(value)
            out[plan.name] = value
        return out

    @classmethod
    def from_mapping(cls: type[R], data: Mapping[str, Any], prefix: str = "") -> R:
        """Validate ``data`` (without a ``schema`` entry) and build the record."""
        plans = _plan(cls)
        if len(data) != len(plans) or not all(p.name in data for p in plans):
            names = [p.name for p in plans]
            for key in data:
                if key not in names:
                    raise SchemaError(
                        cls.SCHEMA, prefix + str(key), data[key], f"fields {', '.join(names)}"
                    )
            missing = next(name for name in names if name not in data)
            raise SchemaError(cls.SCHEMA, prefix + missing, None, "present (field is missing)")
        kwargs: dict[str, Any] = {}
        for plan in plans:
            name = plan.name
            value = data[name]
            kind = plan.kind
            if isinstance(kind, Nested) and value is not None:
                if not isinstance(value, Mapping):
                    raise SchemaError(cls.SCHEMA, prefix + name, value, kind.describe())
                try:
                    value = kind.cls.from_mapping(value, prefix + name + ".")
                except SchemaError as exc:
                    raise SchemaError(cls.SCHEMA, exc.field, exc.value, exc.allowed) from None
            kwargs[name] = value
        try:
            return cls(**kwargs)
        except SchemaError as exc:
            raise SchemaError(cls.SCHEMA, prefix + exc.field, exc.value, exc.allowed) from None

    @classmethod
    def object_schema(cls) -> dict[str, Any]:
        """JSON Schema (draft 2020-12 subset) of the record's object."""
        props: dict[str, Any] = {}
        for f in dataclasses.fields(cls):  # type: ignore[arg-type]
            sub = dict(f.metadata["kind"].json_schema())
            if f.metadata["nullable"]:
                sub = {"anyOf": [sub, {"type": "null"}]}
            sub["description"] = f.metadata["doc"]
            props[f.name] = sub
        return {
            "type": "object",
            "properties": props,
            "required": list(props),
            "additionalProperties": False,
        }


@dataclass(frozen=True, slots=True)
class _FieldPlan:
    """One field's name, kind and compiled check (see :meth:`Num.checker` and kin)."""

    name: str
    kind: Kind
    nullable: bool
    check: Callable[[Any], Any]

    def error(self, schema: str, value: Any) -> SchemaError:
        allowed = self.kind.describe() + (" or null" if self.nullable and value is not None else "")
        return SchemaError(schema, self.name, value, allowed)


_PLANS: dict[type, tuple[_FieldPlan, ...]] = {}


def _plan(cls: type) -> tuple[_FieldPlan, ...]:
    """The record class's fields with their checks, compiled once per class (validation
    runs for every sample received, about a thousand a second per sensor)."""
    plans = _PLANS.get(cls)
    if plans is None:
        plans = tuple(
            _FieldPlan(
                f.name, f.metadata["kind"], f.metadata["nullable"], _checker(f.metadata["kind"])
            )
            for f in dataclasses.fields(cls)
        )
        _PLANS[cls] = plans
    return plans


def _checker(kind: Kind) -> Callable[[Any], Any]:
    if isinstance(kind, Nested):
        cls = kind.cls
        return lambda value: value if isinstance(value, cls) else None
    return kind.checker()


P = TypeVar("P", bound="Payload")


class Payload(Record):
    """A top-level bus payload: a :class:`Record` registered under its ``SCHEMA`` name."""

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if not re.fullmatch(r"valter(\.[a-z0-9_]+)+/[1-9][0-9]*", cls.SCHEMA):
            raise ValueError(f"schema name {cls.SCHEMA!r} must look like 'valter.area.kind/1'")
        if cls.SCHEMA in _REGISTRY and _REGISTRY[cls.SCHEMA].__qualname__ != cls.__qualname__:
            raise ValueError(f"schema {cls.SCHEMA!r} is already defined")
        _REGISTRY[cls.SCHEMA] = cls

    def to_dict(self) -> dict[str, Any]:
        return {"schema": self.SCHEMA, **super().to_dict()}

    def encode(self) -> bytes:
        """The payload as compact UTF-8 JSON."""
        return json.dumps(self.to_dict(), separators=(",", ":"), allow_nan=False).encode()

    @classmethod
    def json_schema(cls) -> dict[str, Any]:
        """The JSON Schema of the encoded payload, ``schema`` included as a constant."""
        body = cls.object_schema()
        body["properties"] = {"schema": {"const": cls.SCHEMA}, **body["properties"]}
        body["required"] = ["schema", *body["required"]]
        return {
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": cls.SCHEMA,
            "description": (cls.__doc__ or "").strip().split("\n\n")[0],
            **body,
        }

    @classmethod
    def decode(cls, data: bytes | str) -> Self:
        """Decode ``data`` as this payload type (its ``schema`` must be ``cls.SCHEMA``)."""
        return decode(data, cls)


def schemas() -> dict[str, type[Payload]]:
    """Every known payload type by schema name (loads the project's schema modules)."""
    _load_project_schemas()
    return dict(_REGISTRY)


def _load_project_schemas() -> None:
    # Imported here, not at module level, because those modules import this one.
    import valter.bus.payloads
    import valter.sensors.schemas  # noqa: F401


def decode(data: bytes | str, expected: type[P] | None = None) -> P | Payload:
    """Parse a received payload into its typed form.

    ``expected`` restricts the accepted schema to one type. Raises :class:`SchemaError`
    for anything that is not a UTF-8 JSON object of a known schema whose every field is
    present, of the right kind, finite and in range.
    """
    try:
        obj = json.loads(data)
    except (UnicodeDecodeError, ValueError) as exc:
        raise SchemaError("?", "", _preview(data), f"a UTF-8 JSON object ({exc})") from None
    if not isinstance(obj, dict):
        raise SchemaError("?", "", _preview(data), "a JSON object")
    name = obj.pop("schema", None)
    if expected is not None:
        if name != expected.SCHEMA:
            raise SchemaError(expected.SCHEMA, "schema", name, repr(expected.SCHEMA))
        return expected.from_mapping(obj)
    if name not in _REGISTRY:
        _load_project_schemas()
    cls = _REGISTRY.get(name) if isinstance(name, str) else None
    if cls is None:
        raise SchemaError("?", "schema", name, "one of " + ", ".join(sorted(_REGISTRY)))
    return cls.from_mapping(obj)


def _preview(data: bytes | str) -> str:
    text = data if isinstance(data, str) else data[:80].decode("utf-8", "replace")
    return text[:80]
