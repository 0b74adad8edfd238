"""The calibration file: eq 7.40 through tail_common's bridge, unit conversions, one-line refusals."""

import pytest
import yaml

from tail_common.acquisition import STANDARD_GRAVITY_M_S2
from tail_common.errors import ConfigError
from tail_rig_bridge.calibration import RigCalibration, default_calibration_path, load_calibration


def test_the_shipped_calibration_is_the_dissertations_gage_bridge():
    cal = load_calibration()
    # eq 7.40: strain = 4 V_out / (V_exc G_amp GF); the dissertation's "0.33 V = 62 ue".
    assert cal.strain_ue(0.33) == pytest.approx(4 * 0.33 / (10.0 * 1000.0 * 2.12) * 1e6)
    assert cal.strain_ue(0.33) == pytest.approx(62.0, rel=0.01)
    assert cal.gage_v(cal.strain_ue(1.234)) == pytest.approx(1.234)
    assert cal.strain_full_scale_ue == pytest.approx(cal.strain_ue(10.0))


def test_raw_to_engineering_units():
    cal = RigCalibration(accelerometer_v_per_g=0.05, pzt_amplifier_gain=30.0, force_ue_per_s2_per_v=2.0)
    assert cal.base_accel_m_s2(0.1) == pytest.approx(2.0 * STANDARD_GRAVITY_M_S2)
    assert cal.pzt_v(cal.dac_v(150.0)) == pytest.approx(150.0) and cal.dac_v(150.0) == pytest.approx(5.0)
    assert cal.force_ue_per_s2(3.0) == 6.0


def _write(tmp_path, change):
    doc = yaml.safe_load(default_calibration_path().read_text())
    body = doc["/**"]["ros__parameters"]
    change(body)
    path = tmp_path / "calibration.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


@pytest.mark.parametrize("change, expected", [
    (lambda b: b.update(pzt_amplifier_gain=-1.0), "pzt_amplifier_gain = -1.0 is out of range"),
    (lambda b: b["strain_gage"].update(gage_factor="two"), "strain_gage.gage_factor = 'two' must be a number"),
    (lambda b: b.pop("accelerometer_v_per_g"), "missing field accelerometer_v_per_g"),
    (lambda b: b.update(gain=3.0), "unknown field gain"),
    (lambda b: b.update(sample_rate_hz=3000.0), "not a whole number of nanoseconds"),
    (lambda b: b.update(max_pzt_voltage_v=500.0), "beyond what the DAC can ask of the amplifier"),
])
def test_a_malformed_calibration_is_one_line_naming_the_file_and_the_field(tmp_path, change, expected):
    path = _write(tmp_path, change)
    with pytest.raises(ConfigError) as info:
        load_calibration(path)
    message = str(info.value)
    assert expected in message and str(path) in message and "\n" not in message


def test_a_missing_or_unreadable_file_is_one_line(tmp_path):
    with pytest.raises(ConfigError) as info:
        load_calibration(tmp_path / "none.yaml")
    assert "\n" not in str(info.value)
    (tmp_path / "bad.yaml").write_text("a: [1,\n")
    with pytest.raises(ConfigError) as info:
        load_calibration(tmp_path / "bad.yaml")
    assert "\n" not in str(info.value)
