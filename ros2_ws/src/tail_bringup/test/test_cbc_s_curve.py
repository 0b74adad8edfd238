"""The cbc_s_curve command's presets: the shipped one is the driver node's default run; bad input is one line."""

import dataclasses

import pytest

from tail_bringup.cbc_s_curve import SCurve, load_preset, preset_names, summary_lines, write_s_curve
from tail_bringup.cli.cbc_s_curve import main
from tail_common.errors import ConfigError
from tail_common.parameters import load_plant_parameters
from tail_controllers.cbc_driver import PRIMARY_S_CURVE, default_driver_settings

PLANT = load_plant_parameters()


def test_the_shipped_s_curve_preset_is_the_driver_nodes_default_run():
    assert "right_8p8hz" in preset_names()
    preset = load_preset("right_8p8hz", PLANT)
    assert preset.driver == default_driver_settings(PLANT, **PRIMARY_S_CURVE)
    assert preset.sweep is not None and (preset.sweep.start_g, preset.sweep.stop_g) == (0.6, 1.6)


def test_an_unknown_preset_is_one_line_naming_the_presets(capsys):
    assert main(["right_9hz"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "right_9hz" in err and "right_8p8hz" in err


@pytest.mark.parametrize("body, words", [
    ("driver: {frequency_hz: 8.8, start_ue: 1, stop_ue: 2, step_ue: 1, initial_forcing_g: 0.5, gain: 1}\n",
     ["unknown field", "gain"]),
    ("driver: {frequency_hz: 8.8, start_ue: 1, stop_ue: 2, step_ue: 1}\n", ["initial_forcing_g"]),
    ("driver: {frequency_hz: 8.8, start_ue: 1, stop_ue: 2, step_ue: 1, initial_forcing_g: 0.5}\n"
     "sweep: {start_g: 1.0, stop_g: 0.5, step_g: 0.1}\n", ["sweep", "start_g < stop_g"]),
    ("drivers: {}\n", ["unknown key drivers"]),
])
def test_a_bad_preset_file_is_refused_with_its_reason(tmp_path, capsys, body, words):
    path = tmp_path / "bad.yaml"
    path.write_text(body)
    with pytest.raises(ConfigError) as err:
        load_preset(str(path), PLANT)
    for w in words:
        assert w in str(err.value)
    assert main([str(path), "--output", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_points_that_were_not_accepted_are_written_with_their_reason(tmp_path):
    preset = load_preset("right_8p8hz", PLANT)
    doc = {"index": 0, "status": "not_converged", "reason": "after 10 iterations ...", "reference_amplitude_ue": 20.0,
           "amplitude_ue": [20.1, 3.0], "forcing_g": 0.6, "fundamental_invasiveness": {"right": 0.01, "left": 0.002},
           "gain_check_change": None, "newton_iterations": 10, "iterations": [{}] * 12, "settle_time_s": 0.5,
           "rig_time_s": 18.0}
    curve = SCurve(dataclasses.replace(preset, sweep=None), (doc,), 18.0, 1.0, None, ())
    (path,) = write_s_curve(curve, tmp_path)
    lines = path.read_text().splitlines()
    assert len(lines) == 2 and lines[1].startswith("0,not_converged,20.0,20.1,0.6,")
    assert "after 10 iterations" in lines[1]
    assert summary_lines(curve) == ["points: 0 accepted of 1",
                                    "point 0 (A 20 ue): not_converged: after 10 iterations ..."]
