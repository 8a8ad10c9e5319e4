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
                      sets: list[str] | None = None, flags: dict[str, Any] | None = None) -> M:
    """Build `model` from the `section` of a YAML file, then `--set` overrides, then CLI flags.

    `--set` keys may name the section (`scenes.rows=6`) or be relative to it (`rows=6`); keys for
    other stages' sections are ignored so that one command line can carry a whole pipeline's sets.
    """
    data: dict[str, Any] = {}
    source = "defaults"
    if path is not None:
        tree = read_yaml(Path(path))
        sec = tree.get(section, {})
        if sec is None:
            sec = {}
        if not isinstance(sec, dict):
            raise ConfigError(f"{path}: section '{section}' must be a mapping")
        data = dict(sec)
        source = str(path)
    for expr in sets or []:
        keys, value = parse_set(expr)
        if keys[0] == section:
            keys = keys[1:]
            if not keys:
                raise ConfigError(f"--set {expr!r}: name a field inside '{section}'")
        elif keys[0] not in model.model_fields:
            if keys[0] in _KNOWN_SECTIONS:
                continue
            raise ConfigError(
                f"--set {expr!r}: '{keys[0]}' is not a field of '{section}' "
                f"(fields: {', '.join(model.model_fields)})"
            )
        _assign(data, keys, value)
        source += " + --set"
    for k, v in (flags or {}).items():
        if v is not None:
            data[k] = v
    try:
        return model.model_validate(data)
    except ValidationError as e:
        raise ConfigError(format_validation_error(e, section, source, data)) from None


def format_validation_error(e: ValidationError, section: str, source: str, data: dict) -> str:
    """One line per problem: `source: section.field = value: what was expected`."""
    lines = []
    for err in e.errors():
        loc = ".".join(str(x) for x in err["loc"])
        if err["type"] == "extra_forbidden":
            lines.append(f"{source}: {section}.{loc}: unknown field")
            continue
        value = err.get("input", "<missing>")
        if err["type"] == "missing":
            lines.append(f"{source}: {section}.{loc}: required field is missing")
            continue
        msg = err["msg"].removeprefix("Value error, ")
        lines.append(f"{source}: {section}.{loc} = {value!r}: {msg}")
    return "; ".join(lines)


#: Section names used by the shipped configs; `--set` for another stage is ignored, not an error.
_KNOWN_SECTIONS = {"plants", "scenes", "render", "dataset", "completion", "completion_train", "stereo",
                   "stereo_train", "stereo_generic", "sgbm", "nbv", "report"}
