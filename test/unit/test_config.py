"""Config loading errors name the key and the file."""

from __future__ import annotations

from pathlib import Path

import pytest

from regen_suspension.config import find_config, load_yaml, require, require_number
from regen_suspension.errors import ConfigError


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"nope\.yaml: file not found"):
        load_yaml(tmp_path / "nope.yaml")


def test_malformed_yaml_reports_line(tmp_path: Path) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text("a: 1\nb: [1, 2\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: invalid YAML at line \d+"):
        load_yaml(f)


def test_top_level_must_be_mapping(tmp_path: Path) -> None:
    f = tmp_path / "list.yaml"
    f.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="top level must be a mapping"):
        load_yaml(f)


def test_require_names_key_and_source() -> None:
    data = {"quarter_car": {"front": {"m_s": 416.5, "name": "x", "flag": True}}}
    assert require(data, "quarter_car.front.m_s", float, "v.yaml") == 416.5
    with pytest.raises(ConfigError, match=r"^v\.yaml: quarter_car\.front\.k_s: missing key$"):
        require(data, "quarter_car.front.k_s", float, "v.yaml")
    with pytest.raises(ConfigError, match="expected float, got str"):
        require(data, "quarter_car.front.name", float, "v.yaml")
    with pytest.raises(ConfigError, match="expected float, got bool"):
        require(data, "quarter_car.front.flag", float, "v.yaml")


def test_require_number_ranges() -> None:
    data = {"a": 1500, "b": -1.0, "c": float("nan")}
    assert require_number(data, "a", min_value=0.0) == 1500.0
    with pytest.raises(ConfigError, match=r"b: must be > 0"):
        require_number(data, "b", min_value=0.0, min_inclusive=False)
    with pytest.raises(ConfigError, match="must be finite"):
        require_number(data, "c")
    with pytest.raises(ConfigError, match="must be <= 100"):
        require_number(data, "a", max_value=100.0)


def test_find_config_unknown_name() -> None:
    with pytest.raises(ConfigError, match="no such config file"):
        find_config("definitely_not_a_config")


def test_config_error_is_not_a_value_error() -> None:
    """argparse swallows ValueError inside type= functions: a ConfigError must never be one."""
    from regen_suspension.errors import UserError

    assert issubclass(ConfigError, UserError) and not issubclass(ConfigError, ValueError)


_ROAD_CASES = {
    "syntax": ("C: 2.56e-4", "C: [1", "invalid YAML at line"),
    "nan": ("C: 2.56e-4", "C: .nan", "must be finite"),
    "negative": ("C: 2.56e-4", "C: -1", "must be > 0"),
    "method": ("method: thesis", "method: bogus", "defaults.method"),
}


@pytest.mark.parametrize("case", sorted(_ROAD_CASES))
@pytest.mark.parametrize("argv", [["road", "--class", "C"], ["road"]])
def test_road_yaml_errors_name_file_and_key(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], case: str, argv: list[str]
) -> None:
    import shutil

    from regen_suspension.cli import main
    from regen_suspension.config import config_dir
    from regen_suspension.physics import road

    cfg = tmp_path / "cfg"
    shutil.copytree(config_dir(), cfg)
    old, new, expect = _ROAD_CASES[case]
    text = (cfg / "road.yaml").read_text()
    assert old in text
    (cfg / "road.yaml").write_text(text.replace(old, new, 1))
    monkeypatch.setenv("REGEN_SUSPENSION_CONFIG_DIR", str(cfg))
    road.load_road_config.cache_clear()
    try:
        out = tmp_path / "r.csv"
        code = main([*argv, "--duration", "1", "--out", str(out)])
        err = capsys.readouterr().err
        assert code == 2, err
        assert err.count("\n") == 1 and "road.yaml" in err and expect in err, err
        assert "invalid road_class_arg value" not in err and "Traceback" not in err
        assert not out.exists()
        code = main(["--debug", *argv, "--duration", "1", "--out", str(out)])
        err = capsys.readouterr().err
        assert code == 2 and "Traceback" in err and expect in err, err
    finally:
        road.load_road_config.cache_clear()


def test_missing_config_dir_is_named(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    from regen_suspension.cli import main
    from regen_suspension.physics import road

    monkeypatch.setenv("REGEN_SUSPENSION_CONFIG_DIR", "/nonexistent/cfg")
    road.load_road_config.cache_clear()
    try:
        code = main(["road", "--duration", "1", "--out", "/nonexistent/x.csv"])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and "REGEN_SUSPENSION_CONFIG_DIR=/nonexistent/cfg" in err, err
    finally:
        road.load_road_config.cache_clear()
