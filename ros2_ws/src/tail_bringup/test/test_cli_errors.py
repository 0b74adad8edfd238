"""Bad input to every executable and command: one line naming the problem and the fix, exit code 2, no traceback.

The cases the first probe of the running graph found ending in a traceback, a silent default or a run
that the check had passed; each is refused before any long work starts.
"""

import json
import subprocess

import pytest
import yaml

from tail_common.testing import installed_executable

NOT_UTF8 = b"\xff\xfe\x00 not text \x80"


def _run(package, executable, *args, env, timeout=120, cwd=None):
    proc = subprocess.run([str(installed_executable(package, executable)), *args], env=env, capture_output=True,
                          timeout=timeout, cwd=cwd)
    lines = [line for line in proc.stderr.decode(errors="replace").splitlines() if line.strip()
             and "[INFO]" not in line and "[WARN]" not in line]
    return proc.returncode, lines


NODE_CASES = [
    # Misspelt parameters: silently ignored by rclpy (allow_undeclared_parameters=False), now refused.
    ("tail_excitation", "excitation_generator", ["-p", "amplitud_g:=3.0"],
     "unknown parameter amplitud_g for excitation_generator; did you mean amplitude_g?"),
    ("tail_plant_sim", "plant_simulator", ["-p", "duraton_s:=1.0"], "did you mean duration_s?"),
    ("tail_controllers", "tail_controller", ["-r", "__ns:=/right_tail", "-p", "cubic_velocity.gain:=1.0"],
     "did you mean cubic_velocity.gain_s_per_ue2?"),
    ("tail_bags", "bag_recorder", ["-p", "segment_duration:=1.0"], "did you mean segment_duration_s?"),
    ("tail_identification", "identification_node", ["-p", "rig.sample_rate_hz:=-1.0"],
     "unknown parameter rig.sample_rate_hz for identification"),
]


@pytest.mark.parametrize("package, executable, args, message", NODE_CASES, ids=[c[1] for c in NODE_CASES])
def test_a_misspelt_node_parameter_is_refused_naming_the_closest_one(package, executable, args, message, ros_env,
                                                                     tmp_path):
    code, lines = _run(package, executable, "--ros-args", *args, env=ros_env, cwd=tmp_path)
    assert code == 2 and len(lines) == 1 and message in lines[0], (code, lines)
    assert list(tmp_path.iterdir()) == []  # refused before anything was created (a recorder's default bag)


def test_bad_files_given_to_the_nodes_are_one_line_each(tmp_path, ros_env):
    bad = tmp_path / "bad.yaml"
    bad.write_bytes(NOT_UTF8)
    broken = tmp_path / "broken_params.yaml"
    broken.write_text("/**:\n  ros__parameters:\n    duration_s: [1.0, 'x'\n")
    mixed = tmp_path / "mixed_params.yaml"
    mixed.write_text("/**:\n  ros__parameters:\n    rig.initial_strain_ue: [1.0, 'x']\n")
    cases = [
        ("tail_plant_sim", "plant_simulator", ["-p", f"rig_file:={bad}"], "is not UTF-8 text"),
        ("tail_plant_sim", "plant_simulator", ["-p", f"model_file:={bad}"], "is not UTF-8 text"),
        ("tail_excitation", "excitation_generator", ["-p", f"program_file:={bad}"], "is not UTF-8 text"),
        ("tail_identification", "identification_node", ["-p", f"base_file:={bad}"], "is not UTF-8 text"),
        ("tail_identification", "identification_node", ["-p", f"output_file:={tmp_path}"], "is a directory"),
        ("tail_plant_sim", "plant_simulator", ["--params-file", str(broken)], "is not valid YAML"),
        ("tail_plant_sim", "plant_simulator", ["--params-file", str(mixed)], "must be a non-empty list of one type"),
        ("tail_plant_sim", "plant_simulator", ["--params-file", str(tmp_path / "missing.yaml")], "does not exist"),
    ]
    for package, executable, args, message in cases:
        code, lines = _run(package, executable, "--ros-args", *args, env=ros_env)
        assert code == 2 and len(lines) == 1 and message in lines[0], (executable, args, code, lines)


def _experiment(tmp_path, **changes):
    doc = {"experiment": {"name": "probe", "duration_s": 1.0,
                          "controllers": {"right": {"law": "cubic_velocity"}, "left": {"law": "zero"}},
                          "excitation_program": {"output": "shaker", "steps": [
                              {"kind": "sine", "amplitude_g": 1.0, "frequency_hz": 18.0, "duration_s": 1.0}]}}}
    doc["experiment"].update(changes)
    path = tmp_path / "experiment.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


CHECK_CASES = [
    ({"schedule": [{"at_s": 0.5, "tail": "right", "parameters": {"law": "pid"}}]},
     "the right controller would refuse its change at 0.5 s", "law = 'pid' is not accepted"),
    ({"schedule": [{"at_s": 0.5, "tail": "right", "parameters": {"safety.voltage_limit_v": 100.0}}]},
     "safety.voltage_limit_v is fixed at start (read-only)", ""),
    ({"schedule": [{"at_s": 0.5, "tail": "left", "parameters": {"law": "neural"}}]},
     "trained at sample rate 1000.0 Hz", ""),
    ({"controllers": {"right": {"law": "neural"}, "left": {"law": "zero"}}}, "experiment.controllers.right",
     "trained at sample rate 1000.0 Hz"),
    ({"controllers": {"right": {"safety.voltage_limit_v": 1e9}, "left": {}}},
     "safety.voltage_limit_v = 1e+09 V exceeds the rig's hardware limit of 200 V", ""),
    ({"controllers": {"right": {"safety.slew_limit_v_per_s": 1e300}, "left": {}}},
     "exceeds the rig's hardware slew limit of 100000 V/s", ""),
    ({"controllers": {"right": {"sample_rate_hz": 1000.0}, "left": {}}}, "the rig samples at 2000 Hz", ""),
    ({"controllers": {"right": {"cubic_velocity.gain": 1.0}, "left": {}}},
     "unknown controller parameter cubic_velocity.gain; did you mean cubic_velocity.gain_s_per_ue2?", ""),
    ({"excitation_program": {"output": "shaker", "steps": [
        {"kind": "sine", "amplitude_g": 50.0, "frequency_hz": 18.0, "duration_s": 1.0}]}},
     "asks for 50 g of base acceleration; the rig's shaker gives at most 10 g", ""),
    ({"excitation_program": {"output": "shaker", "steps": [{"kind": "random", "rms_g": 1.0, "duration_s": 1e7}]},
      "duration_s": 0}, "the program lasts 1e+07 s; accepted: at most", ""),
    ({"excitation_program": {"output": "shaker", "steps": [
        {"kind": "frequency_sweep", "amplitude_g": 1.0, "start_hz": 17.0, "stop_hz": 18.0, "step_hz": 1e-9,
         "settle_s": 1.0, "measure_s": 1.0}]}, "duration_s": 0}, "has 1e+09 points; accepted: at most 100000", ""),
]


@pytest.mark.parametrize("changes, message, also", CHECK_CASES, ids=[c[1][:40] for c in CHECK_CASES])
def test_check_refuses_what_the_run_would_refuse_in_one_line(changes, message, also, tmp_path, ros_env):
    code, lines = _run("tail_bringup", "run_experiment", str(_experiment(tmp_path, **changes)), "--check",
                       env=ros_env)
    assert code == 2 and len(lines) == 1 and message in lines[0] and also in lines[0], (code, lines)


def test_the_commands_refuse_a_non_utf8_file_and_an_output_dir_that_is_a_file_before_any_work(tmp_path, ros_env):
    bad = tmp_path / "bad.yaml"
    bad.write_bytes(NOT_UTF8)
    a_file = tmp_path / "a_file"
    a_file.write_text("not a directory")
    cases = [
        ("tail_bringup", "run_experiment", [str(bad), "--check"], "is not UTF-8 text"),
        ("tail_bringup", "main_job", ["--output-dir", str(a_file)], "is a file, not a directory"),
        ("tail_bringup", "main_job", ["--output-dir", str(a_file / "sub")], "cannot be created"),
        ("tail_analysis", "response_curves", ["fig3_2", "--output-dir", str(a_file)], "is a file, not a directory"),
        ("tail_analysis", "train_neurocontroller", ["--output-dir", str(a_file)], "is a file, not a directory"),
        ("tail_identification", "identify_parameters", ["--base", str(bad), str(tmp_path)], "not UTF-8"),
        ("tail_identification", "identify_parameters", ["--output", str(tmp_path), str(tmp_path)], "is a directory"),
    ]
    for package, executable, args, message in cases:
        code, lines = _run(package, executable, *args, env=ros_env, timeout=60)
        assert code == 2 and len(lines) == 1 and message in lines[0], (executable, args, code, lines)


def test_a_weight_file_nested_200k_deep_is_one_line(tmp_path):
    from tail_common.errors import ConfigError
    from tail_controllers.neural_weights import load_weights

    deep = tmp_path / "deep.json"
    deep.write_text("[" * 200_000 + "]" * 200_000)
    huge = tmp_path / "huge.json"
    huge.write_text(json.dumps({"format": "x", "pad": "x" * (5 << 20)}))
    for path, message in ((deep, "nested too deeply"), (huge, "a weight file is a few kB")):
        with pytest.raises(ConfigError, match=message) as err:
            load_weights(path, "right", 1000.0)
        assert "\n" not in str(err.value)
