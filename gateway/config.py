"""The gateway's configuration: one declaration per option, read from a TOML file and flags.

Every option is a field of :class:`GatewayConfig`, declared once in :mod:`gateway.options`
with its :mod:`valter.schema` kind (range, unit), default and doc. Its name is the TOML key (top
level, ``snake_case``) and the flag (``--kebab-case``); a flag given on the command line
overrides the file. Unknown keys and bad values are refused at start with a
:class:`ConfigError` naming the key, the value and what is allowed. Units are in the
names: ``_mm`` millimetres, ``_deg`` degrees, ``_ms`` milliseconds, ``_s`` seconds,
``gain`` 1/s.
"""

from __future__ import annotations

import argparse
import json
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

from gateway.options import REPEATED, BusOptions, CorrectionOptions, LimitOptions, LineOptions
from valter.argv import add_record_flags, parse_text, read_text_file
from valter.schema import Record, SchemaError, fields_of


class ConfigError(ValueError):
    """A configuration key or value that is not allowed; the message says which and why."""


@dataclass(frozen=True)
class GatewayConfig(BusOptions, LimitOptions, CorrectionOptions, LineOptions, Record):
    """The validated configuration: the options of :mod:`gateway.options`, in the order
    line, correction, limits, bus (dataclass fields run from the last base to the first)."""

    SCHEMA = "gateway config"

    @cached_property
    def nominal(self):
        """The nominal :mod:`valter.workpiece` shape of ``workpiece``, or None: loaded once
        (every ALTER session's corrector asks for it; a mesh took tens of ms to load)."""
        from valter.sensors.ultrasound import load_workpiece

        return load_workpiece(self.workpiece) if self.workpiece else None

    def check_consistency(self) -> None:
        from valter.workpiece import Cylinder

        try:
            nominal = self.nominal
        except ValueError as exc:
            raise SchemaError(self.SCHEMA, "workpiece", self.workpiece[:80], str(exc)) from None
        if self.estimator == "cylinder" and not isinstance(nominal, Cylinder):
            raise SchemaError(self.SCHEMA, "estimator", self.estimator, "a cylinder workpiece")
        lo, hi = self.min_standoff_mm, self.max_standoff_mm
        if lo >= hi:
            raise SchemaError(self.SCHEMA, "min_standoff_mm", lo, f"below max_standoff_mm = {hi}")
        if not lo <= self.standoff_mm <= hi:
            raise SchemaError(
                self.SCHEMA, "standoff_mm", self.standoff_mm,
                f"within [min_standoff_mm, max_standoff_mm] = [{lo}, {hi}]",
            )  # fmt: skip
        if self.reopen_initial_s > self.reopen_max_s:
            raise SchemaError(
                self.SCHEMA, "reopen_initial_s", self.reopen_initial_s,
                f"at most reopen_max_s = {self.reopen_max_s}",
            )  # fmt: skip

    def replace(self, **changes: Any) -> GatewayConfig:
        """A copy with ``changes`` validated like the file's values."""
        return build_config({**self.to_dict(), **changes}, "replace")


def option_names() -> tuple[str, ...]:
    """Every option's name (TOML key), in declaration order."""
    return tuple(plan.name for plan in fields_of(GatewayConfig))


def build_config(values: Mapping[str, Any], source: str = "config") -> GatewayConfig:
    """Validate ``values`` (option name -> value; missing names take their defaults).

    A string is accepted for any option as it would be written after its flag
    (``"2,0"`` for ``cpus``)."""
    names = option_names()
    for key in values:
        if key not in names:
            raise ConfigError(f"{source}: unknown key {key!r}; allowed keys: {', '.join(names)}")
    out: dict[str, Any] = {}
    for plan in fields_of(GatewayConfig):
        raw = values.get(plan.name, plan.default)
        checked = plan.check(raw)
        if checked is None and isinstance(raw, str):
            try:
                checked = plan.kind.parse(raw)
            except ValueError:
                checked = None
        if checked is None:
            raise ConfigError(f"{source}: {plan.name} = {raw!r}; allowed: {plan.allowed()}")
        out[plan.name] = checked
    try:
        return GatewayConfig(**out)
    except SchemaError as exc:
        raise ConfigError(
            f"{source}: {exc.field} = {exc.value!r}; allowed: {exc.allowed}"
        ) from None


def load_toml(path: str | Path) -> dict[str, Any]:
    """The mapping of a TOML config file; ConfigError names the file and the problem
    (unreadable, larger than 1 MiB, not UTF-8, not TOML, nested too deeply)."""
    try:
        return parse_text(read_text_file(path), path, tomllib.loads, "TOML", "arrays or tables")
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def options_markdown() -> str:
    """The table of every option, defaults as TOML values (docs/gateway.md,
    "Configuration", holds this text)."""
    rows = ["| TOML key / flag | allowed | default | meaning |", "|---|---|---|---|"]
    for plan in fields_of(GatewayConfig):
        default = list(plan.default) if isinstance(plan.default, tuple) else plan.default
        flag = "--" + plan.name.replace("_", "-")
        cells = (f"`{plan.name}` `{flag}`", plan.allowed(), f"`{json.dumps(default)}`", plan.doc)
        rows.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(rows) + "\n"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """One flag per option; their defaults are None so the file's values show through."""
    group = parser.add_argument_group("options (also TOML keys of --config, flags win)")
    add_record_flags(group, GatewayConfig, repeat=REPEATED, note=lambda p: f" [TOML {p.name}]")


def config_from_args(args: argparse.Namespace) -> GatewayConfig:
    """The file of ``args.config`` (if any) overridden by the flags that were given."""
    values: dict[str, Any] = {}
    source = "flags"
    if getattr(args, "config", None):
        values.update(load_toml(args.config))
        source = f"{args.config} and flags"
    for key in option_names():
        given = getattr(args, key, None)
        if given is not None:
            values[key] = given
    return build_config(values, source)
