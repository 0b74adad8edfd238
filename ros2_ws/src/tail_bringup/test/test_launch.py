"""The launch files: their arguments run as they are, they start the bring-up's nodes and end with the plant.

ros2launch is not installable here: what the launch files decide lives in tail_bringup.launch_arguments
and is tested here; the files themselves are checked to use only that, launch and launch_ros.
"""

import ast
import subprocess
import sys

import pytest
import yaml

from tail_bringup.graph import InProcessGraph
from tail_bringup.launch_arguments import (
    END_OF_RUN_PROCESS,
    IdentificationLaunchArguments,
    RigLaunchArguments,
    arguments_from_strings,
    declared_arguments,
    end_of_run_process,
    identification_launch_nodes,
    launch_node_options,
    launch_nodes,
    rig_graph,
)
from tail_common.errors import ConfigError
from tail_common.testing import repository_root
from tail_identification.plan import PlanSettings, identification_plan

LAUNCH = repository_root() / "ros2_ws" / "src" / "tail_bringup" / "launch"


def _defaults(kind):
    return arguments_from_strings(kind, {name: default for name, default, _ in declared_arguments(kind)})


def test_the_defaults_start_the_rig_with_open_loop_controllers_and_a_plant_that_ends_the_launch():
    args = _defaults(RigLaunchArguments)
    assert args == RigLaunchArguments()  # the declared defaults are the dataclass's, read back exactly
    specs = launch_nodes(args)
    assert [(s.name, s.package) for s in specs] == [
        ("right_controller", "tail_controllers"), ("left_controller", "tail_controllers"),
        ("excitation_generator", "tail_excitation"), ("plant_simulator", "tail_plant_sim")]
    plant = specs[-1]
    assert plant.name == END_OF_RUN_PROCESS and plant.parameters["shutdown_when_done"] is True
    assert plant.parameters["duration_s"] == 10.0 and plant.parameters["wait_for_controllers"] == "both"
    generator = specs[2].parameters
    assert generator["amplitude_g"] == 3.0 and generator["pluck_tail"] == "right" and generator["duration_s"] == 10.0
    assert all(s.parameters["law"] == "zero" for s in specs[:2])
    # Every node is bound to the plant's session: a second rig on the domain is not theirs (issue 18).
    session = plant.parameters["session_id"]
    assert session and all(s.parameters["session_id"] == session for s in specs[:3])
    assert launch_nodes(args)[-1].parameters["session_id"] != session  # a new session per launch


def test_a_run_until_stopped_does_not_end_the_launch_and_recording_starts_the_recorder_first():
    args = arguments_from_strings(RigLaunchArguments, {"duration_s": "0", "record": "true", "bag": "bags/x",
                                                       "left_law": "none", "right_law": "cubic_velocity"})
    specs = launch_nodes(args)
    assert specs[0].name == "bag_recorder" and specs[0].parameters == {"output": "bags/x"}
    assert [s.name for s in specs[1:]] == ["right_controller", "excitation_generator", "plant_simulator"]
    plant = specs[-1].parameters
    assert plant["shutdown_when_done"] is False and plant["wait_for_controllers"] == "right"
    assert plant["min_strain_subscribers"] == 1  # the recorder subscribes before the first sample
    assert specs[1].parameters["law"] == "cubic_velocity"
    assert specs[1].parameters["min_command_subscribers"] == 2  # the recorder is matched before the loop starts


@pytest.mark.parametrize("values, message", [
    ({"amplitude_g": "fast"}, "launch argument amplitude_g:='fast' must be a float"),
    ({"right_law": "pid"}, "right_law = 'pid' is not accepted"),
    ({"amplitude_g": "50.0"}, "amplitude_g = 50.0 is out of range"),
    ({"record": "yes"}, "launch argument record:='yes' must be a bool"),
    ({"right_law": "none", "left_law": "none"}, "both none"),
    ({"amplitud_g": "3"}, "unknown launch argument amplitud_g"),
    ({"duration_s": "0.3"}, "falls after the program's end"),  # the inline pluck at 0.5 s
])
def test_a_bad_argument_is_refused_in_one_line(values, message):
    with pytest.raises(ConfigError) as err:
        launch_nodes(arguments_from_strings(RigLaunchArguments, values))
    assert message in str(err.value) and "\n" not in str(err.value)


def test_the_identification_launch_runs_the_plans_experiment_recorded(tmp_path):
    args = arguments_from_strings(IdentificationLaunchArguments, {"experiment": "clamped_left", "bag": "b"})
    specs = identification_launch_nodes(args, tmp_path)
    experiment = next(e for e in identification_plan(
        __import__("tail_common.parameters").parameters.load_plant_parameters(), PlanSettings(seed=0))
        if e.name == "clamped_left")
    assert specs[0].name == "bag_recorder" and specs[0].parameters == {"output": "b"}
    plant = specs[-1].parameters
    assert all(plant[k] == v for k, v in experiment.rig.items())
    assert plant["duration_s"] == experiment.duration_s and plant["shutdown_when_done"] is True
    program = yaml.safe_load((tmp_path / "clamped_left_program.yaml").read_text())
    assert specs[-2].parameters["program_file"] == str(tmp_path / "clamped_left_program.yaml") and program


def test_rig_emulator_starts_the_target_the_arming_step_and_the_bridge_in_place_of_the_plant():
    args = arguments_from_strings(RigLaunchArguments, {"rig": "emulator", "duration_s": "4", "seed": "3"})
    specs = launch_nodes(args)
    names = [s.name for s in specs]
    assert names == ["right_controller", "left_controller", "excitation_generator", "emulated_target", "rig_arming",
                     "rig_bridge"] and end_of_run_process(args) == "rig_bridge"
    target, arming, bridge = specs[3:]
    assert target.plain and launch_node_options(target)["cmd"][0].endswith("tail_emulated_target")
    port = bridge.parameters["target_port"]
    cmd = list(target.arguments)
    assert cmd[cmd.index("--port") + 1] == str(port) and cmd[cmd.index("--seed") + 1] == "3"
    assert bridge.parameters["duration_s"] == 4.0 and bridge.parameters["shutdown_when_done"] is True
    assert bridge.parameters["hello_after_segments"] == 1  # (the program's pluck at 0.5 s is not lost)
    session = bridge.parameters["session_id"]
    assert session and all(s.parameters["session_id"] == session for s in specs[:3])
    assert not arming.plain and arming.executable == "tail_arm_rig"


def test_rig_udp_starts_only_the_bridge_to_the_given_target_and_refuses_a_bad_port():
    args = arguments_from_strings(RigLaunchArguments, {"rig": "udp", "target_host": "10.0.0.7", "target_port": "4000"})
    specs = launch_nodes(args)
    assert [s.name for s in specs][-2:] == ["rig_arming", "rig_bridge"] and not any(s.plain for s in specs)
    assert specs[-1].parameters["target_host"] == "10.0.0.7" and specs[-1].parameters["target_port"] == 4000
    with pytest.raises(ConfigError, match="target_port"):
        arguments_from_strings(RigLaunchArguments, {"rig": "udp", "target_port": "70000"})
    with pytest.raises(ConfigError, match="rig"):
        arguments_from_strings(RigLaunchArguments, {"rig": "hardware"})
    assert end_of_run_process(_defaults(RigLaunchArguments)) == END_OF_RUN_PROCESS


def test_the_default_graph_runs_as_it_is(ros_domain):
    # The launch's default graph, shortened, in one process: it runs and its plant finishes.
    graph = rig_graph(RigLaunchArguments(duration_s=0.6))
    with InProcessGraph(graph, domain_id=ros_domain) as g:
        assert g.spin_until(lambda: g.plant.done, timeout_s=120)
        assert g.plant.rig.k == 1200 and g.plant.fault is None
        assert g.plant.settings.shutdown_when_done  # (its process would exit, ending the launch)


@pytest.mark.parametrize("name", ["rig", "record", "identification"])
def test_the_launch_files_use_only_launch_launch_ros_and_the_bring_up(name):
    path = LAUNCH / f"{name}.launch.py"
    subprocess.run([sys.executable, "-m", "py_compile", str(path)], check=True)
    tree = ast.parse(path.read_text())
    imported = {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    imported |= {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert imported <= {"launch", "launch_ros", "tail_bringup"}, imported
    assert "generate_launch_description" in {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    actions = (repository_root() / "ros2_ws/src/tail_bringup/tail_bringup/launch_actions.py").read_text()
    assert "OnProcessExit" in actions and "Shutdown" in actions and "end_of_run_process" in actions
