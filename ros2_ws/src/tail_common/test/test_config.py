"""Typed configuration: strict loading and one-line errors that name the field and the range."""

import dataclasses
import math

import pytest
import yaml

from tail_common.config import flatten, unflatten
from tail_common.errors import ConfigError
from tail_common.parameters import (
    PlantParameters,
    default_plant_parameters_path,
    load_plant_parameters,
    write_plant_parameters,
)
from tail_model.integrator import minimum_rate_hz
from tail_model.rig import RigConfig, load_rig_config


def _write(tmp_path, doc, name="params.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(doc))
    return path


def _shipped_model() -> dict:
    return yaml.safe_load(default_plant_parameters_path().read_text())


def test_shipped_parameters_are_the_dissertations():
    p = load_plant_parameters()
    assert p.right.natural_frequency_hz == 9.135 and p.left.natural_frequency_hz == 9.05
    assert p.right.linear_damping_per_s == 0.01357 and p.left.linear_damping_per_s == 0.01856
    assert p.right.quadratic_damping_per_ue == 3.157e-4 and p.left.quadratic_damping_per_ue == 1.958864e-4
    assert p.right.cubic_stiffness_per_s2_ue2 == -3.675e-2 and p.left.cubic_stiffness_per_s2_ue2 == -2.977e-3
    assert p.right.parametric_gain_per_s2_g == 161.549 and p.left.parametric_gain_per_s2_g == 275.129
    assert p.coupling_per_s2 == 87.0


def test_missing_value_is_refused_with_its_name(tmp_path):
    doc = _shipped_model()
    del doc["/**"]["ros__parameters"]["left"]["quadratic_damping_per_ue"]
    with pytest.raises(ConfigError) as err:
        load_plant_parameters(_write(tmp_path, doc))
    message = str(err.value)
    assert "missing field left.quadratic_damping_per_ue" in message
    assert ">= 0" in message and "\n" not in message


def test_wrong_signed_value_is_refused_with_range(tmp_path):
    doc = _shipped_model()
    doc["/**"]["ros__parameters"]["right"]["linear_damping_per_s"] = -0.01
    with pytest.raises(ConfigError) as err:
        load_plant_parameters(_write(tmp_path, doc))
    assert "right.linear_damping_per_s = -0.01 is out of range; accepted: >= 0 (1/s)" in str(err.value)


def test_unknown_field_and_wrong_type_are_refused(tmp_path):
    doc = _shipped_model()
    doc["/**"]["ros__parameters"]["right"]["natural_freq_hz"] = 9.0
    with pytest.raises(ConfigError, match="unknown field right.natural_freq_hz"):
        load_plant_parameters(_write(tmp_path, doc))
    doc = _shipped_model()
    doc["/**"]["ros__parameters"]["coupling_per_s2"] = "eighty-seven"
    with pytest.raises(ConfigError, match="coupling_per_s2 = 'eighty-seven' must be a number"):
        load_plant_parameters(_write(tmp_path, doc))


def test_missing_file_and_bad_yaml(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_plant_parameters(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("right: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_plant_parameters(bad)


def test_parameter_file_round_trip(tmp_path):
    p = load_plant_parameters().replace(coupling_per_s2=91.5, right={"parametric_gain_per_s2_g": 170.0})
    path = tmp_path / "identified.yaml"
    write_plant_parameters(path, p, header="identified by a test")
    assert load_plant_parameters(path) == p
    assert path.read_text().startswith("# identified by a test\n/**:\n  ros__parameters:")


def test_dotted_keys_equal_nesting():
    nested = {"a": {"b": 1, "c": {"d": [1.0, 2.0]}}}
    assert unflatten(flatten(nested)) == nested
    assert flatten(nested) == {"a.b": 1, "a.c.d": [1.0, 2.0]}


def test_rig_defaults_and_validation():
    rig = load_rig_config()
    assert rig == RigConfig()  # the shipped file states the defaults
    with pytest.raises(ConfigError, match="sample_rate_hz = 3000 gives a sample period"):
        dataclasses.replace(rig, sample_rate_hz=3000.0)
    with pytest.raises(ConfigError, match="clamped_tail = 'both' is not accepted"):
        dataclasses.replace(rig, clamped_tail="both")


def test_too_slow_sample_rate_is_refused_with_the_accepted_range():
    rig = dataclasses.replace(load_rig_config(), sample_rate_hz=100.0)
    with pytest.raises(ConfigError) as err:
        rig.check_against(load_plant_parameters())
    message = str(err.value)
    assert message.startswith("sample_rate_hz x integrator_substeps = 100 Hz is too slow")
    bound = math.ceil(minimum_rate_hz(load_plant_parameters(), rig.max_base_accel_g))
    assert f"accepted: sample_rate_hz x integrator_substeps >= {bound} Hz" in message
    # Five substeps at 100 Hz integrate at 500 Hz, which the same check accepts.
    dataclasses.replace(rig, integrator_substeps=5).check_against(load_plant_parameters())


def test_tail_parameters_validate_when_built_in_code():
    p = load_plant_parameters()
    with pytest.raises(ConfigError, match="natural_frequency_hz = 0.0 is out of range; accepted: > 0 \\(Hz\\)"):
        dataclasses.replace(p.right, natural_frequency_hz=0.0)
    assert isinstance(p, PlantParameters)
