"""Load a stage's typed config: defaults < YAML file section < `--set a.b=c` overrides < CLI flags.

Validation errors name the file, the field, the value and what was expected.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

from sempnbv_cli.errors import ConfigError

M = TypeVar("M", bound=BaseModel)


def read_yaml(path: Path) -> dict[str, Any]:
    """Parse a YAML mapping with the safe loader; a clear ConfigError otherwise."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: config file not found")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise ConfigError(f"{path}{where}: not valid YAML: {getattr(e, 'problem', e)}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of stage sections, got {type(data).__name__}")
    return data


def parse_set(expr: str) -> tuple[list[str], Any]:
    """`a.b.c=value` → (['a','b','c'], value parsed as YAML scalar/list)."""
    if "=" not in expr:
        raise ConfigError(f"--set {expr!r}: expected KEY=VALUE, e.g. --set scenes.rows=6")
    key, raw = expr.split("=", 1)
    keys = [k for k in key.strip().split(".") if k]
    if not keys:
        raise ConfigError(f"--set {expr!r}: empty key")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    return keys, value


def _assign(tree: dict[str, Any], keys: list[str], value: Any) -> None:
    node = tree
    for k in keys[:-1]:
        nxt = node.get(k)
        if not isinstance(nxt, dict):
            nxt = {}
            node[k] = nxt
        node = nxt
    node[keys[-1]] = value


def load_stage_config(model: type[M], section: str, path: Path | None = None,
                      sets: list[str] | None = None, flags: dict[str, Any] | None = None,
                      flag_names: dict[str, str] | None = None) -> M:
    """Build `model` from the `section` of a YAML file, then `--set` overrides, then CLI flags.

    `--set` keys may name the section (`scenes.rows=6`) or be relative to it (`rows=6`); keys for
    other stages' sections are ignored so that one command line can carry a whole pipeline's sets.
    A validation error blames what gave the value: the file, the `--set` expression or the flag
    (`flag_names` maps a field to its option, default `--field-name`).
    """
    data: dict[str, Any] = {}
    origin: dict[tuple[str, ...], str] = {}     # key path → where its value came from
    if path is not None:
        data = _file_section(Path(path), section)
        origin.update({(k,): str(path) for k in data})
    for expr in sets or []:
        keys = _set_keys(model, section, expr)
        if keys is None:
            continue
        keys, value = keys
        _assign(data, keys, value)
        origin = {k: v for k, v in origin.items() if k[:len(keys)] != tuple(keys)}
        origin[tuple(keys)] = f"--set {expr.strip()}"
    for k, v in (flags or {}).items():
        if v is not None:
            keys = tuple(k.split("."))      # a dotted flag field sets a nested one (options.completer)
            _assign(data, list(keys), v)
            origin = {key: src for key, src in origin.items() if key[:len(keys)] != keys}
            origin[keys] = (flag_names or {}).get(k) or f"--{keys[-1].replace('_', '-')}"
    try:
        return model.model_validate(data)
    except ValidationError as e:
        raise ConfigError(format_validation_error(e, section, origin)) from None


def _file_section(path: Path, section: str) -> dict[str, Any]:
    sec = read_yaml(path).get(section, {})
    if sec is None:
        return {}
    if not isinstance(sec, dict):
        raise ConfigError(f"{path}: section '{section}' must be a mapping")
    return dict(sec)


def _set_keys(model: type[BaseModel], section: str, expr: str) -> tuple[list[str], Any] | None:
    """The key path inside `section` and the value of one `--set`; None for another stage's section."""
    keys, value = parse_set(expr)
    if keys[0] == section:
        keys = keys[1:]
        if not keys:
            raise ConfigError(f"--set {expr!r}: name a field inside '{section}'")
    elif keys[0] not in model.model_fields:
        if keys[0] in _KNOWN_SECTIONS:
            return None
        raise ConfigError(f"--set {expr!r}: '{keys[0]}' is not a field of '{section}' "
                          f"(fields: {', '.join(model.model_fields)})")
    return keys, value


def _blame(loc: tuple[str, ...], origin: dict[tuple[str, ...], str]) -> str:
    """The source of the value at `loc`: the key path of `origin` that holds it, else the sources of the keys
    inside it (a check of a whole sub-config, or of the config at loc ()), else the defaults."""
    for n in range(len(loc), 0, -1):
        if loc[:n] in origin:
            return origin[loc[:n]]
    inside = [src for key, src in origin.items() if key[:len(loc)] == loc]
    return " + ".join(dict.fromkeys(inside)) or "defaults"


def format_validation_error(e: ValidationError, section: str, origin: dict[tuple[str, ...], str]) -> str:
    """One line per problem: `source: section.field = value: what was expected`, where source is the file,
    `--set expression` or `--flag value` that gave the value."""
    lines = []
    for err in e.errors():
        loc = tuple(str(x) for x in err["loc"])
        source = _blame(loc, origin)
        field = ".".join((section, *loc))
        if err["type"] == "extra_forbidden":
            lines.append(f"{source}: {field}: unknown field")
        elif err["type"] == "missing":
            lines.append(f"{source}: {field}: required field is missing")
        else:
            value = err.get("input", "<missing>")
            msg = err["msg"].removeprefix("Value error, ")
            if loc and source.startswith("--") and not source.startswith("--set "):
                source = f"{source} {value!r}"      # a flag: name it with the offending value
            lines.append(f"{source}: {field} = {value!r}: {msg}")
    return "; ".join(lines)


#: Section names used by the shipped configs; `--set` for another stage is ignored, not an error.
_KNOWN_SECTIONS = {"plants", "scenes", "render", "dataset", "completion", "completion_train", "stereo",
                   "stereo_train", "stereo_generic", "sgbm", "nbv", "report"}
