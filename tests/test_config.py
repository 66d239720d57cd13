"""The strict configuration schema (pipeline.config): unknown keys, wrong values,
--print-config, and the packaged defaults as the one source of default values."""

from __future__ import annotations

import json
import logging

import pytest
import yaml

from pipeline.calibrate.config import FitSection, load_fit_config
from pipeline.cli import main
from pipeline.config import SECTIONS, ConfigError, packaged_defaults
from pipeline.validate.config import ValidateSection, load_validate_config

SCHEMAS = {"fit": FitSection, "validate": ValidateSection}


def _params(tmp_path, text: str):
    path = tmp_path / "params.yaml"
    path.write_text(text, "utf-8")
    return path


def _one_line(exc: pytest.ExceptionInfo) -> str:
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


def test_misspelt_nested_key_fails_and_names_the_nearest(tmp_path):
    # the old silent case: the fit ran with 12 starts while the user asked for 4
    path = _params(tmp_path, "fit:\n  multistart: {n_start: 4}\n")
    with pytest.raises(ConfigError) as exc:
        load_fit_config(path)
    assert _one_line(exc) == (
        f"{path}: fit.multistart.n_start: unknown key; did you mean n_starts?"
    )


@pytest.mark.parametrize(
    ("text", "where", "near"),
    [
        ("fit:\n  decimat: 4\n", "fit.decimat", "decimate"),
        ("fit:\n  supply_stage: {local: {max_nfv: 3}}\n", "fit.supply_stage.local.max_nfv",
         "max_nfev"),
        ("fit:\n  free:\n    h_a: {min: 1, max: 3, lgo: true}\n", "fit.free.h_a.lgo", "log"),
        ("fit:\n  signals: {x: {sigma: sensor, wieght: 2}}\n", "fit.signals.x.wieght", "weight"),
        ("validate:\n  solvr: {rtol: 1.0e-6}\n", "validate.solvr", "solver"),
        ("validate:\n  solver: {rtoll: 1.0e-6}\n", "validate.solver.rtoll", "rtol"),
    ],
)
def test_unknown_key_names_its_path_and_the_nearest_valid_key(tmp_path, text, where, near):
    path = _params(tmp_path, text)
    load = load_fit_config if text.startswith("fit") else load_validate_config
    with pytest.raises(ConfigError) as exc:
        load(path)
    assert _one_line(exc) == f"{path}: {where}: unknown key; did you mean {near}?"


def test_misspelt_section_name_is_an_error_other_sections_are_left_alone(tmp_path):
    with pytest.raises(ConfigError, match=r"valdate: unknown section; did you mean validate\?"):
        load_validate_config(_params(tmp_path, "valdate:\n  workers: 1\n"))
    # a section of another tool in a shared params.yaml is not this package's business
    assert load_validate_config(_params(tmp_path, "dvc_plots: {a: 1}\n")).workers >= 1


@pytest.mark.parametrize(
    ("over", "where", "value", "defect"),
    [
        ({"fd": {"rel_step": "abc"}}, "fit.fd.rel_step", "'abc'", "valid number"),
        ({"multistart": {"n_starts": 2.5}}, "fit.multistart.n_starts", "2.5", "valid integer"),
        ({"workers": 0}, "fit.workers", "0", "greater than or equal to 1"),
        ({"discrepancy": "l2"}, "fit.discrepancy", "'l2'", "'rms' or 'none'"),
        ({"signals": {"x": {"sigma": -1}}}, "fit.signals.x.sigma", "-1", "must be > 0"),
        ({"free": {"h_a": {"min": 5, "max": 1}}}, "fit.free.h_a", None, "min 5 is not below max 1"),
        ({"flags": {"corr_max": 1.5}}, "fit.flags.corr_max", "1.5", "less than or equal to 1"),
    ],
)
def test_wrong_type_or_range_names_the_key_and_the_value(over, where, value, defect):
    with pytest.raises(ConfigError) as exc:
        load_fit_config(overrides=over)
    msg = _one_line(exc)
    assert msg.startswith(f"command line: {where}")
    if value is not None:
        assert f"{where} = {value}:" in msg
    assert defect in msg


def test_validate_section_values_are_checked(tmp_path):
    with pytest.raises(ConfigError, match=r"validate\.modes\.0 = 'replai'"):
        load_validate_config(overrides={"modes": ["replai"]})
    with pytest.raises(ConfigError, match=r"validate\.workers = 'two'.*valid integer"):
        load_validate_config(_params(tmp_path, "validate:\n  workers: two\n"))
    with pytest.raises(ConfigError, match=r"wait_timout_s: not a controller setting; did you mean"):
        load_validate_config(overrides={"controller": {"wait_timout_s": 1.0}})


@pytest.mark.parametrize("section", sorted(SECTIONS))
def test_every_packaged_default_is_accepted_and_required(section):
    schema = SCHEMAS[section]
    defaults = packaged_defaults(section)
    schema.model_validate(defaults)  # every key of defaults.yaml is known and valid
    # ... and the schema has no default of its own for any of them: defaults.yaml is the
    # one place of each default value (a key left out of it fails)
    for key in defaults:
        with pytest.raises(Exception, match="Field required"):
            schema.model_validate({k: v for k, v in defaults.items() if k != key})


def test_the_project_params_yaml_is_valid():
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "params.yaml"
    assert load_fit_config(path).multistart.n_starts == 12
    assert load_validate_config(path).modes == ["replay", "predict"]


def test_typed_config_keeps_merge_semantics(tmp_path):
    path = _params(tmp_path, "fit:\n  local: {max_nfev: 7}\n  supply_stage: {local: {ftol: 0.5}}\n")
    cfg = load_fit_config(path, {"multistart": {"seed": 3}})
    assert cfg.local.max_nfev == 7 and cfg.local.ftol == packaged_defaults("fit")["local"]["ftol"]
    assert cfg.multistart.seed == 3 and cfg.multistart.n_starts > 0
    stage = cfg.supply_stage  # its local: fit.local, then supply_stage.local
    assert stage.local.max_nfev == packaged_defaults("fit")["supply_stage"]["local"]["max_nfev"]
    assert stage.local.ftol == 0.5 and stage.local.xtol == cfg.local.xtol
    assert stage.fixed == {"regulator": 1.0} and stage.multistart is None


def _merged(section: str, path, overrides: dict) -> dict:
    from pipeline.config import deep_merge

    user = (yaml.safe_load(path.read_text("utf-8")) or {}).get(section) or {}
    return deep_merge(deep_merge(packaged_defaults(section), user), overrides)


def test_fit_print_config_prints_the_merged_section_and_runs_nothing(tmp_path, capsys):
    path = _params(tmp_path, "fit:\n  decimate: 7\n  local: {max_nfev: 9}\n")
    code = main(["fit", "--config", str(path), "--seed", "5", "--workers", "1",
                 "--runs", str(tmp_path / "no-such-folder"), "--print-config"])
    out = capsys.readouterr().out
    assert code == 0
    printed = yaml.safe_load(out)
    assert list(printed) == ["fit"]
    assert printed["fit"] == _merged("fit", path, {"multistart": {"seed": 5}, "workers": 1})
    assert printed["fit"]["multistart"]["seed"] == 5 and printed["fit"]["decimate"] == 7
    assert load_fit_config(overrides=printed["fit"]).decimate == 7  # and it loads back


@pytest.mark.parametrize("command", ["validate", "design"])
def test_validate_and_design_print_config(tmp_path, capsys, command):
    path = _params(tmp_path, "validate:\n  supply: model\n")
    argv = [command, "--config", str(path), "--workers", "3", "--print-config"]
    if command == "validate":
        argv += ["--modes", "replay"]
    assert main(argv) == 0
    printed = yaml.safe_load(capsys.readouterr().out)
    over = {"workers": 3, **({"modes": ["replay"]} if command == "validate" else {})}
    assert printed == {"validate": _merged("validate", path, over)}
    assert printed["validate"]["supply"] == "model"


@pytest.mark.parametrize("command", ["fit", "validate", "design"])
def test_bad_config_is_one_line_on_stderr_and_exit_2(tmp_path, capsys, command):
    section = "fit" if command == "fit" else "validate"
    key = "multistart: {n_start: 4}" if command == "fit" else "solvr: {rtol: 1.0e-6}"
    path = _params(tmp_path, f"{section}:\n  {key}\n")
    argv = [command, "--config", str(path), "--runs", str(tmp_path)]
    if command == "design":
        argv += ["--params", str(tmp_path / "params.json"), "--out", str(tmp_path / "d")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    near = "n_starts" if command == "fit" else "solver"
    assert len(err) == 1 and err[0].startswith(f"eer {command}: {path}: {section}.")
    assert err[0].endswith(f"unknown key; did you mean {near}?")
    assert not (tmp_path / "d").exists()


def test_library_warnings_go_through_logging(tmp_path, caplog):
    from pipeline.calibrate.params_file import read_fit_record
    from pipeline.schema import FIT_STATUS_NFEV

    path = tmp_path / "params.json"
    path.write_text(json.dumps({"parameters": {}, "fit": {"status": FIT_STATUS_NFEV}}), "utf-8")
    with caplog.at_level(logging.WARNING, logger="pipeline"):
        read_fit_record(path)
    assert [r.name for r in caplog.records] == ["pipeline.fit_record"]  # the one reader
    assert "stopped at its evaluation limit" in caplog.records[0].getMessage()
    logging.getLogger("pipeline.fit_record").setLevel(logging.ERROR)  # an API user silences it
    try:
        caplog.clear()
        read_fit_record(path)
        assert not caplog.records
    finally:
        logging.getLogger("pipeline.fit_record").setLevel(logging.NOTSET)


def test_design_needs_out_unless_it_prints_the_config(tmp_path, capsys):
    assert main(["design", "--params", str(tmp_path / "params.json")]) == 2
    assert capsys.readouterr().err.strip() == "eer design: --out DIR is required"
