"""The planner table and spec parsing (sempnbv_cli.planners): names, arguments, organ aliases, errors."""

import importlib

import pytest

from sempnbv_cli.config.nbv import PlannerOptions
from sempnbv_cli.errors import InputError
from sempnbv_cli.planners import PLANNERS, make_planner, parse_planner_list, parse_planner_spec
from sempnbv_cli.planners.even import EvenSpacePlanner
from sempnbv_cli.planners.random_views import RandomPlanner

ISSUE_NAMES = ("even", "random", "oracle", "volumetric", "pred", "pred-rings", "whole", "semp", "stem", "leaf",
               "flower", "sim")


def test_table_has_the_issue_names_and_every_entry_is_a_planner_class():
    assert tuple(PLANNERS) == ISSUE_NAMES
    for name, (module, cls, _) in PLANNERS.items():
        c = getattr(importlib.import_module(module), cls)
        for attr in ("needs_completer", "needs_ground_truth", "plan"):
            assert hasattr(c, attr), (name, attr)


@pytest.mark.parametrize("text, name, arg", [
    ("even", "even", None), ("even:11", "even", "11"), (" Even:4 ", "even", "4"), ("pred:r1000", "pred", "r1000"),
    ("semp", "semp", None), ("semp:leaf", "semp", "leaf"), ("stem", "stem", "stem"), ("FLOWER", "flower", "flower"),
    ("pred-rings", "pred-rings", None),
])
def test_spec_parsing(text, name, arg):
    spec = parse_planner_spec(text)
    assert (spec.name, spec.arg, spec.text) == (name, arg, text.strip())


def test_organ_names_build_forced_semp():
    for organ in ("stem", "leaf", "flower"):
        module, cls, forced = PLANNERS[organ]
        assert (module, cls, forced) == ("sempnbv_cli.planners.semp", "SempNBVPlanner", organ)


def test_unknown_planner_error_lists_the_valid_names():
    with pytest.raises(InputError) as e:
        parse_planner_spec("greedy:3")
    msg = str(e.value)
    assert "'greedy:3'" in msg and "\n" not in msg
    for name in ISSUE_NAMES:
        assert name in msg


@pytest.mark.parametrize("bad", ["even:", "stem:2", ""])
def test_malformed_specs_are_input_errors(bad):
    with pytest.raises(InputError):
        parse_planner_spec(bad)


def test_list_parsing_splits_commas_keeps_order_and_drops_duplicates():
    specs = parse_planner_list(["even:11,whole", "semp", "even:11", "random"])
    assert [(s.name, s.arg) for s in specs] == [("even", "11"), ("whole", None), ("semp", None), ("random", None)]
    with pytest.raises(InputError):
        parse_planner_list([" , "])


def test_make_planner_builds_the_class_with_its_argument():
    p = make_planner("even:4", PlannerOptions(even_jitter=False))
    assert isinstance(p, EvenSpacePlanner) and p.step_n == 4 and p.n_views == 20 and p.name == "even:4"
    assert not p.options.even_jitter
    assert isinstance(make_planner("random"), RandomPlanner)
    with pytest.raises(InputError, match="even:abc"):
        make_planner("even:abc")


def test_completer_suffix_labels_predictive_planners_only():
    spec = parse_planner_spec("whole/truth")
    assert (spec.name, spec.arg, spec.completer) == ("whole", None, "truth")
    assert make_planner(spec).name == "whole/truth" and make_planner(spec).completer_mode == "truth"
    assert make_planner("whole").completer_mode == "model" and make_planner("whole").name == "whole"
    assert make_planner("semp", PlannerOptions(completer="none")).name == "semp/none"
    assert [s.text for s in parse_planner_list("whole,whole/truth,whole/none")] == ["whole", "whole/truth",
                                                                                    "whole/none"]
    with pytest.raises(InputError, match="unknown completer"):
        parse_planner_spec("whole/perfect")
    with pytest.raises(InputError, match="takes no '/truth'"):
        make_planner("even:11/truth")
