"""CLI flags that override config fields: each flag's help, type and choices come from its pydantic Field.

A command lists the fields it exposes (`ConfigFlags`); `config_command` adds one Typer option per field to
the command in place of its `overrides` parameter and hands the given values back to it. Values are checked
by the config (`load_stage_config`), whose errors name the flag, the field and what was expected.
"""

from __future__ import annotations

import functools
import inspect
import types
import typing
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import typer
from pydantic import BaseModel
from pydantic_core import PydanticUndefined

from sempnbv_cli.config.loader import load_stage_config

#: The values of a command's config flags, by option parameter name (None where a flag was not given).
Overrides = dict[str, Any]


def split_commas(values: list[str]) -> list[str]:
    """Repeated and/or comma-separated option values → one list."""
    return [v.strip() for item in values for v in item.split(",") if v.strip()]


@dataclass(frozen=True)
class Flag:
    """One option overriding one config field. decls: option names (default `--field-name`); note: what the
    option adds to the field's description (CLI-only forms); parse: option value → field value (default: lists
    split at commas); metavar: shown instead of the type (choices are shown without asking)."""

    field: str
    decls: tuple[str, ...] = ()
    note: str = ""
    parse: Callable[[Any], Any] | None = None
    metavar: str | None = None


@dataclass(frozen=True)
class _CliType:
    python: type                   # what Typer parses
    choices: tuple[str, ...] = ()  # from a Literal
    many: bool = False             # a repeatable option (list / tuple[X, ...] field)


def _cli_type(annotation: Any) -> _CliType:
    """The Typer type of a config field's annotation: scalars, Literal choices, optional and list/tuple of them."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType) and type(None) in args:
        (inner,) = [a for a in args if a is not type(None)]
        return _cli_type(inner)
    if origin is Literal:
        return _CliType(type(args[0]), tuple(str(a) for a in args))
    if origin in (list, tuple) and (origin is list or (len(args) == 2 and args[1] is Ellipsis)):
        item = _cli_type(args[0])
        if not item.many:
            return _CliType(item.python, item.choices, many=True)
    if annotation in (int, float, str, bool):
        return _CliType(annotation)
    raise TypeError(f"no CLI flag for a field of type {annotation!r}")


class ConfigFlags:
    """The flags of one stage config: `model` loaded from `section` of the YAML file, `--set`, then the flags."""

    def __init__(self, model: type[BaseModel], section: str, *flags: Flag) -> None:
        self.model, self.section, self.flags = model, section, flags
        for f in flags:
            field_info(model, f.field)
        self.names = {f.field: (f.decls[0] if f.decls else _default_decl(f.field)) for f in flags}

    def _param_name(self, flag: Flag) -> str:
        return f"{self.section}__{flag.field.replace('.', '__')}"

    def help(self, flag: Flag) -> str:
        return field_help(self.model, flag.field, flag.note, self.section)

    def parameters(self) -> list[inspect.Parameter]:
        """One keyword parameter per flag, annotated for Typer, default None (the config decides)."""
        return [inspect.Parameter(self._param_name(f), inspect.Parameter.KEYWORD_ONLY, default=None,
                                  annotation=self._annotation(f)) for f in self.flags]

    def _annotation(self, flag: Flag) -> Any:
        info = field_info(self.model, flag.field)
        kind = _cli_type(info.annotation)
        decls = flag.decls or (_default_decl(flag.field),)
        if kind.python is bool:
            decls = (f"{decls[0]}/--no-{decls[0].removeprefix('--')}", *decls[1:])
        metavar = flag.metavar or (f"[{'|'.join(kind.choices)}]" if kind.choices else None)
        typ = list[kind.python] if kind.many else kind.python
        return Annotated[typ | None, typer.Option(*decls, help=self.help(flag),
                                                  metavar=metavar, show_default=False)]

    def given(self, overrides: Overrides) -> dict[str, Any]:
        """{field: value} of the flags given on the command line, parsed to the field's form."""
        out = {}
        for f in self.flags:
            value = overrides.get(self._param_name(f))
            if value is None or (isinstance(value, list) and not value):
                continue
            kind = _cli_type(field_info(self.model, f.field).annotation)
            if f.parse is not None:
                value = f.parse(value)
            elif kind.many and kind.python is str:
                value = split_commas(value)
            out[f.field] = value
        return out

    def load(self, path: Path | None, sets: list[str] | None, overrides: Overrides,
             extra: dict[str, Any] | None = None) -> Any:
        """The stage config: defaults < `path`'s section < `--set` < the flags given < `extra` (fields the
        command fixes)."""
        return load_stage_config(self.model, self.section, path, sets, self.given(overrides) | (extra or {}),
                                 flag_names=self.names)


def _default_decl(field: str) -> str:
    return "--" + field.rsplit(".", 1)[-1].replace("_", "-")


def field_info(model: type[BaseModel], field: str) -> Any:
    """The pydantic FieldInfo of `field`, which may be dotted into nested config models (options.completer)."""
    head, _, rest = field.partition(".")
    if head not in model.model_fields:
        raise ValueError(f"{model.__name__} has no field {head!r}")
    info = model.model_fields[head]
    return field_info(info.annotation, rest) if rest else info


def field_help(model: type[BaseModel], field: str, note: str = "", section: str = "") -> str:
    """A field's description as option help, with the option's note and the config key and default."""
    info = field_info(model, field)
    text = (info.description or field.replace("_", " ")).rstrip(".")
    text = text[:1].upper() + text[1:]
    if note:
        text += f"; {note}"
    default = info.default
    key = f"{section}.{field}" if section else field
    if default is PydanticUndefined:
        where = f"config: {key}"
    else:
        shown = ", ".join(str(v) for v in default) if isinstance(default, (list, tuple)) else str(default)
        where = f"config: {key}, default {'none' if default is None or not shown else shown}"
    return f"{text} ({where})."


def config_command(fn: Callable[..., Any], *groups: ConfigFlags) -> Callable[..., Any]:
    """`fn` as a Typer command whose `overrides` parameter becomes one option per flag of `groups`; `fn` gets
    the given values as `overrides` (pass it to `ConfigFlags.load`)."""
    sig = inspect.signature(fn, eval_str=True)
    if "overrides" not in sig.parameters:
        raise TypeError(f"{fn.__name__} needs an `overrides` parameter for its config flags")
    flag_params = [p for g in groups for p in g.parameters()]
    params = []
    for p in sig.parameters.values():
        if p.name == "overrides":
            params += flag_params
        else:
            params.append(p.replace(kind=inspect.Parameter.KEYWORD_ONLY))
    names = {p.name for p in flag_params}

    @functools.wraps(fn)
    def command(**kwargs: Any) -> Any:
        overrides = {k: kwargs.pop(k) for k in list(kwargs) if k in names}
        return fn(**kwargs, overrides=overrides)

    del command.__wrapped__             # Typer reads the signature below, not fn's
    command.__signature__ = sig.replace(parameters=params)      # type: ignore[attr-defined]
    command.__annotations__ = {p.name: p.annotation for p in params}
    return command
