"""scripts/simulate's CLI (pam_controller.sim.cli.main) and its defaults files."""

import json

import pytest
import yaml

from pam_controller.sim import cli, defaults
from pam_controller.sim.metrics import METRIC_KEYS, SUMMARY_STATS

BASE = [
    "--scenario",
    "step",
    "--plant",
    "C1",
    "--controller",
    "smcbndo",
    "--rate",
    "125",
    "--duration",
    "2",
]


def _json(capsys, argv):
    assert cli.main(argv) == 0
    captured = capsys.readouterr()
    return json.loads(captured.out), captured.err


def test_json_single_run_has_exactly_the_keys(capsys):
    out, _ = _json(capsys, [*BASE, "--ideal", "--json"])
    assert tuple(out) == cli.JSON_KEYS
    assert set(out["metrics"]) == set(METRIC_KEYS)
    assert out["monte_carlo"] is None and out["ideal"] is True and out["paper_mode"] is False
    assert out["amplitude_m"] == 0.015 and out["duration_s"] == pytest.approx(2.0)
    # --rate 125: the ideal file's rates: 125.0 entry (docs/TUNING_125HZ.md), not the paper's 150
    tuned = defaults.load_defaults(defaults.IDEAL_DEFAULTS).at_rate(125.0)
    assert out["parameters"]["lambda_per_s"] == tuned.smc["smcbndo"]["step"].lambda_per_s


def test_json_paper_mode_flag(capsys):
    argv = [
        "--scenario",
        "sine",
        "--plant",
        "C1",
        "--controller",
        "smc",
        "--rate",
        "1000",
        "--ideal",
        "--duration",
        "2",
        "--json",
    ]
    out, _ = _json(capsys, argv)
    assert out["paper_mode"] is True
    assert out["parameters"]["boundary_layer_mps"] == 10.0 and out["parameters"]["b_star"] == 0.5
    out, _ = _json(capsys, [*argv, "--gamma", "5"])
    assert out["paper_mode"] is False and out["parameters"]["boundary_layer_mps"] == 5.0


def test_json_monte_carlo_summary_and_progress_on_stderr(capsys):
    out, err = _json(capsys, [*BASE, "--monte-carlo", "3", "--spread", "0.1", "--json"])
    assert out["monte_carlo"] == {"n_plants": 3, "spread": 0.1}
    m = out["metrics"]
    assert set(m) == set(METRIC_KEYS) | {"n_diverged", "n_chattering"}
    for key in METRIC_KEYS:
        assert set(m[key]) == set(SUMMARY_STATS)
    assert "100 %" in err


def test_monte_carlo_is_reproducible_with_seed(capsys):
    argv = [*BASE, "--monte-carlo", "2", "--json", "--seed", "3"]
    a, _ = _json(capsys, argv)
    b, _ = _json(capsys, argv)
    assert a["metrics"] == b["metrics"]


def test_text_output_is_readable(capsys):
    assert cli.main([*BASE, "--ideal"]) == 0
    text = capsys.readouterr().out
    assert "smcbndo at 125 Hz" in text and "rms_error_m" in text
    with pytest.raises(json.JSONDecodeError):
        json.loads(text)


@pytest.mark.parametrize(
    "change,expected",
    [
        ({"--scenario": "ramp"}, "step"),
        ({"--controller": "lqr"}, "smcbndo"),
        ({"--plant": "C9"}, "C1, C2, C3"),
        ({"--plant": "missing.yaml"}, "FILE.yaml"),
        ({"--rate": "-5"}, "1000, 500, 250, 200, 125"),
        ({"--rate": "300"}, "1000, 500, 250, 200, 125"),
        ({"--spread": "1.0", "--monte-carlo": "2"}, "[0, 1)"),
        ({"--spread": "0.1"}, "--monte-carlo"),
        ({"--b-star": "1.5"}, "b_star"),
        ({"--duration": "0.5"}, "--duration"),
    ],
)
def test_bad_input_exits_2_naming_valid_values(capsys, change, expected):
    argv = list(BASE)
    for flag, value in change.items():
        if flag in argv:
            argv[argv.index(flag) + 1] = value
        else:
            argv += [flag, value]
    assert cli.main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert expected in captured.err


def test_flags_of_other_controllers_are_refused(capsys):
    pid = [a if a != "smcbndo" else "pid" for a in BASE]
    assert cli.main([*pid, "--lambda", "100"]) == 2
    assert "smc and smcbndo only" in capsys.readouterr().err
    smc = [a if a != "smcbndo" else "smc" for a in BASE]
    assert cli.main([*smc, "--c2", "20"]) == 2
    assert "smcbndo only" in capsys.readouterr().err


def test_plant_file_is_accepted(tmp_path, capsys):
    from pam_model.coefficients import C2, save_coefficients

    path = tmp_path / "plant.yaml"
    save_coefficients(C2, path)
    argv = [a if a != "C1" else str(path) for a in BASE]
    out, _ = _json(capsys, [*argv, "--ideal", "--json"])
    assert out["plant"] == str(path) and out["amplitude_m"] == 0.015  # files use 15 mm


def test_shipped_defaults_load_with_paper_values():
    """The ideal file's top level holds the paper's values (paper mode); its 125 Hz entry and the
    hardware file hold the 125 Hz tuning (docs/TUNING_125HZ.md, test_targets_125hz.py)."""
    for path in (defaults.IDEAL_DEFAULTS, defaults.HARDWARE_DEFAULTS):
        d = defaults.load_defaults(path)
        assert d.plant_rate_hz == 1000.0 and d.mass_kg == 1.0
        if path == defaults.HARDWARE_DEFAULTS:
            continue
        step = d.smc["smcbndo"]["step"]
        assert (
            step.lambda_per_s,
            step.boundary_layer_mps,
            step.eta_mps2,
            step.f_star_fraction,
            step.b_star,
            step.d_max_fraction,
        ) == (150.0, 2.0, 0.2, 0.3, 0.3, 0.1)
        sine = d.smc["smc"]["sine"]
        assert (sine.boundary_layer_mps, sine.f_star_fraction, sine.b_star) == (10.0, 0.5, 0.5)


def test_defaults_refuse_unknown_keys(tmp_path):
    data = yaml.safe_load(defaults.IDEAL_DEFAULTS.read_text())
    data["smc"]["step"]["lamda_per_s"] = 100.0
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(
        defaults.DefaultsError, match=r"bad.yaml: smc.step: unknown key.*lamda_per_s"
    ):
        defaults.load_defaults(path)
    data = yaml.safe_load(defaults.IDEAL_DEFAULTS.read_text())
    data["extra"] = 1
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(defaults.DefaultsError, match="extra"):
        defaults.load_defaults(path)


def test_defaults_rates_entry_is_validated_and_replaces_whole_sections(tmp_path):
    data = yaml.safe_load(defaults.IDEAL_DEFAULTS.read_text())
    entry = data["rates"][125.0]
    entry["smcbndo"] = {"step": {"lambda_per_s": 42.0}, "sine": {}, "exercise": {}}
    path = tmp_path / "rates.yaml"
    path.write_text(yaml.safe_dump(data))
    d = defaults.load_defaults(path)
    assert d.at_rate(125.0).smc["smcbndo"]["step"].lambda_per_s == 42.0
    assert d.at_rate(125.0).smc["smcbndo"]["sine"] == defaults.SmcParams()  # replaced, not merged
    assert d.at_rate(500.0).smc["smcbndo"]["step"].lambda_per_s == 150.0  # no entry: top level
    entry["smcbndo"]["step"]["lamda_per_s"] = 1.0
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(defaults.DefaultsError, match=r"rates\.125\.0: smcbndo\.step: unknown key"):
        defaults.load_defaults(path)
    data["rates"][125.0] = {"schema_version": 1}
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(defaults.DefaultsError, match="rates.125.0: unknown key"):
        defaults.load_defaults(path)


def test_command_delay_comes_from_the_hardware_file_and_can_be_overridden(capsys):
    shipped = defaults.load_defaults(defaults.HARDWARE_DEFAULTS)
    out, _ = _json(capsys, [*BASE, "--json"])
    assert out["command_delay_s"] == shipped.command_delay_s
    out, _ = _json(capsys, [*BASE, "--json", "--command-delay", "0.003"])
    assert out["command_delay_s"] == 0.003
    out, _ = _json(capsys, [*BASE, "--ideal", "--json"])
    assert out["command_delay_s"] == 0.0  # ideal mode: no delay


@pytest.mark.parametrize("extra", [["--ideal", "--command-delay", "0.004"],
                                   ["--command-delay", "-0.001"]])
def test_bad_command_delay_exits_2(capsys, extra):
    assert cli.main([*BASE, *extra]) == 2
    assert "--command-delay" in capsys.readouterr().err


def test_simulation_delays_are_validated(tmp_path):
    data = yaml.safe_load(defaults.HARDWARE_DEFAULTS.read_text())
    data["simulation"]["command_delay_s"] = -1.0
    with pytest.raises(defaults.DefaultsError, match="simulation.command_delay_s"):
        defaults.defaults_from_mapping(data, "f.yaml")
    data["simulation"]["command_delay_s"] = 0.0
    data["simulation"]["disturbance_delay_ticks"] = 0.5
    with pytest.raises(defaults.DefaultsError, match="simulation.disturbance_delay_ticks"):
        defaults.defaults_from_mapping(data, "f.yaml")


def test_paper_values_run_the_papers_tuning_at_125_hz(capsys):
    """--paper-values: the ideal file's top level (section 6.1: lambda 150, Gamma 2 on the step)
    at 125 Hz, where plain --ideal takes the rate's tuned entry (docs/TUNING_125HZ.md)."""
    argv = ["--scenario", "step", "--plant", "C1", "--controller", "smc", "--rate", "125",
            "--ideal", "--duration", "2", "--json"]
    tuned, _ = _json(capsys, argv)
    paper, _ = _json(capsys, [*argv, "--paper-values"])
    assert paper["parameters"]["lambda_per_s"] == 150.0
    assert paper["parameters"]["boundary_layer_mps"] == 2.0
    assert paper["parameters"]["dt_s"] == 0.008
    assert tuned["parameters"]["lambda_per_s"] != 150.0
    assert not paper["paper_mode"]  # paper mode is the paper's values at the plant's 1 kHz


def test_paper_values_need_ideal(capsys):
    assert cli.main([*BASE, "--paper-values"]) == 2
    assert "--paper-values" in capsys.readouterr().err
