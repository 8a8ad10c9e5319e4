import pytest

from sempnbv_cli.config import ScenesConfig, load_stage_config
from sempnbv_cli.errors import ConfigError


def test_precedence_defaults_file_set_flags(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("scenes:\n  n: 10\n  rows: 3\n  cols: 4\n")
    cfg = load_stage_config(ScenesConfig, "scenes", p, ["scenes.rows=5", "cols=2"], {"n": 7, "seed": None})
    assert (cfg.n, cfg.rows, cfg.cols, cfg.seed) == (7, 5, 2, 0)


def test_nested_set_and_other_sections_ignored(tmp_path):
    cfg = load_stage_config(ScenesConfig, "scenes", None, ["scenes.pot.height_m=[0.1, 0.15]", "plants.sheet_px=99"])
    assert cfg.pot.height_m == (0.1, 0.15)


@pytest.mark.parametrize("sets, fragment", [
    (["scenes.rows=abc"], "scenes.rows = 'abc'"),
    (["scenes.rows=0"], "greater than or equal to 1"),
    (["scenes.spacing_m=5"], "scenes.spacing_m = 5"),
    (["scenes.colour=red"], "scenes.colour: unknown field"),
    (["colour=red"], "'colour' is not a field"),
    (["rowsisbad"], "expected KEY=VALUE"),
    (["scenes.pot.top_radius_m=[0.2, 0.1]"], "increasing pair"),
])
def test_validation_names_field_value_and_expectation(sets, fragment):
    with pytest.raises(ConfigError) as e:
        load_stage_config(ScenesConfig, "scenes", None, sets)
    assert fragment in str(e.value)


def test_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_stage_config(ScenesConfig, "scenes", tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("scenes: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_stage_config(ScenesConfig, "scenes", bad)
    unknown = tmp_path / "unknown.yaml"
    unknown.write_text("scenes:\n  rowz: 3\n")
    with pytest.raises(ConfigError, match=r"scenes.rowz: unknown field"):
        load_stage_config(ScenesConfig, "scenes", unknown)


def test_yaml_is_loaded_safely(tmp_path):
    p = tmp_path / "evil.yaml"
    p.write_text("scenes: !!python/object/apply:os.system ['echo hi']\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_stage_config(ScenesConfig, "scenes", p)


@pytest.mark.parametrize("name", ["ci", "quick", "paper"])
def test_shipped_configs_validate(name):
    from pathlib import Path

    root = Path(__file__).resolve().parents[2] / "configs"
    cfg = load_stage_config(ScenesConfig, "scenes", root / f"{name}.yaml")
    assert cfg.spacing_m == pytest.approx(0.60)


def test_errors_blame_the_source_of_the_value(tmp_path):
    """A bad value names where it came from: the file, the --set expression or the flag (defect 9)."""
    p = tmp_path / "c.yaml"
    p.write_text("scenes:\n  rows: 0\n  cols: 2\n")
    with pytest.raises(ConfigError) as e:
        load_stage_config(ScenesConfig, "scenes", p)
    assert str(e.value) == f"{p}: scenes.rows = 0: Input should be greater than or equal to 1"
    with pytest.raises(ConfigError) as e:
        load_stage_config(ScenesConfig, "scenes", p, ["scenes.rows=3", "scenes.cols=-3"])
    assert str(e.value) == "--set scenes.cols=-3: scenes.cols = -3: Input should be greater than or equal to 1"
    with pytest.raises(ConfigError) as e:
        load_stage_config(ScenesConfig, "scenes", p, ["rows=2"], {"n": 0}, flag_names={"n": "--count"})
    assert str(e.value) == "--count 0: scenes.n = 0: Input should be greater than or equal to 1"
    with pytest.raises(ConfigError) as e:     # a nested --set replaces only its own key of the file's value
        load_stage_config(ScenesConfig, "scenes", None, ["scenes.pot.taper=[0.9, 0.1]"])
    assert str(e.value).startswith("--set scenes.pot.taper=[0.9, 0.1]: scenes.pot = ")


def test_run_nbv_blames_a_bad_set_not_the_config_file(tmp_path):
    from typer.testing import CliRunner

    from sempnbv_cli.cli.app import app

    p = tmp_path / "c.yaml"
    p.write_text("nbv:\n  views: 4\n")
    r = CliRunner().invoke(app, ["run-nbv", "--config", str(p), "--set", "nbv.views=-3", "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "Traceback" not in r.output
    assert "error: --set nbv.views=-3: nbv.views = -3: Input should be greater than or equal to 1" in r.output
    assert str(p) not in r.output and not (tmp_path / "o").exists()
