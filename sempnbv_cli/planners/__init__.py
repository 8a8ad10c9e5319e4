"""Next-best-view planners: the explicit name → class table and `make_planner`.

A planner spec is `name` or `name:arg` (`even:11`, `pred:r1000`, `semp`, `stem`), optionally followed by the
completion that a predictive planner gets, `/model`, `/truth` or `/none` (`whole/truth`; default
`options.completer`); its episodes are labelled with that suffix unless it is the model. The organ names stem, leaf
and flower are SemP-NBV forced to that organ (`SempNBVPlanner("stem")`). The table names each class by module
and attribute and imports it only when a planner is built, so that `sempnbv --help` and the planners that need
no completion model never import torch.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import get_args

from sempnbv_cli.config.nbv import CompleterMode, PlannerOptions
from sempnbv_cli.errors import InputError
from sempnbv_cli.planners.base import Planner

#: Planner name → (module, class, argument forced by the name or None).
PLANNERS: dict[str, tuple[str, str, str | None]] = {
    "even": ("sempnbv_cli.planners.even", "EvenSpacePlanner", None),
    "random": ("sempnbv_cli.planners.random_views", "RandomPlanner", None),
    "oracle": ("sempnbv_cli.planners.oracle", "OraclePlanner", None),
    "volumetric": ("sempnbv_cli.planners.volumetric", "VolumetricPlanner", None),
    "pred": ("sempnbv_cli.planners.pred", "PredNBVPlanner", None),
    "pred-rings": ("sempnbv_cli.planners.pred", "PredRingsPlanner", None),
    "whole": ("sempnbv_cli.planners.whole", "WholeNBVPlanner", None),
    "semp": ("sempnbv_cli.planners.semp", "SempNBVPlanner", None),
    "stem": ("sempnbv_cli.planners.semp", "SempNBVPlanner", "stem"),
    "leaf": ("sempnbv_cli.planners.semp", "SempNBVPlanner", "leaf"),
    "flower": ("sempnbv_cli.planners.semp", "SempNBVPlanner", "flower"),
    "sim": ("sempnbv_cli.planners.sim", "SimNBVPlanner", None),
}
COMPLETER_MODES: tuple[str, ...] = get_args(CompleterMode)


@dataclass(frozen=True)
class PlannerSpec:
    """A parsed planner spec: table name, argument (None if not given), the text it came from and the completer
    mode it asks for (None: the options' default)."""

    name: str
    arg: str | None
    text: str
    completer: str | None = None


def parse_planner_spec(text: str) -> PlannerSpec:
    """`name` or `name:arg` → PlannerSpec; InputError naming the valid planners for an unknown name."""
    raw = text.strip()
    body, slash, mode = raw.partition("/")
    mode = mode.strip().lower() if slash else None
    if slash and mode not in COMPLETER_MODES:
        raise InputError(f"planner {raw!r}: unknown completer {mode!r} after '/'; expected one of "
                         f"{', '.join(COMPLETER_MODES)}")
    name, sep, arg = body.partition(":")
    name = name.strip().lower()
    if name not in PLANNERS:
        raise InputError(f"unknown planner {raw!r}; valid planners: {', '.join(PLANNERS)} "
                         "(with an argument as name:arg, e.g. even:11, pred:r1000)")
    forced = PLANNERS[name][2]
    arg = arg.strip() if sep else None
    if sep and not arg:
        raise InputError(f"planner {raw!r}: empty argument after ':'")
    if forced is not None and arg is not None:
        raise InputError(f"planner {raw!r}: {name} takes no argument (it is semp:{forced})")
    return PlannerSpec(name, forced if forced is not None else arg, raw, mode)


def parse_planner_list(values: list[str] | tuple[str, ...] | str) -> list[PlannerSpec]:
    """Comma-separated and/or repeated specs (`even:11,whole,semp`) → PlannerSpecs, duplicates removed."""
    items = [values] if isinstance(values, str) else list(values)
    out: list[PlannerSpec] = []
    seen: set[tuple[str, str | None]] = set()
    for item in items:
        for part in item.split(","):
            if not part.strip():
                continue
            spec = parse_planner_spec(part)
            if (spec.name, spec.arg, spec.completer) not in seen:
                seen.add((spec.name, spec.arg, spec.completer))
                out.append(spec)
    if not out:
        raise InputError(f"no planner given; valid planners: {', '.join(PLANNERS)}")
    return out


def planner_class(spec: PlannerSpec | str) -> type:
    """The class of a spec (imported now)."""
    spec = parse_planner_spec(spec) if isinstance(spec, str) else spec
    module, cls, _ = PLANNERS[spec.name]
    try:
        return getattr(importlib.import_module(module), cls)
    except (ImportError, AttributeError) as e:
        raise InputError(f"planner {spec.text!r}: its implementation {module}.{cls} is not available ({e})"
                         ) from None


def make_planner(spec: PlannerSpec | str, options: PlannerOptions | None = None) -> Planner:
    """Build a fresh planner (one per episode) from a spec; a bad argument is an InputError naming the spec."""
    spec = parse_planner_spec(spec) if isinstance(spec, str) else spec
    cls = planner_class(spec)
    options = options or PlannerOptions()
    try:
        planner = cls(spec.arg, options)
    except ValueError as e:
        raise InputError(f"planner {spec.text!r}: {e}") from None
    if getattr(planner, "needs_completer", False):
        planner.completer_mode = spec.completer or options.completer
        if planner.completer_mode != "model":
            planner.name = f"{planner.name}/{planner.completer_mode}"
    elif spec.completer is not None:
        raise InputError(f"planner {spec.text!r}: {spec.name} uses no completion, so it takes no '/{spec.completer}'")
    return planner
