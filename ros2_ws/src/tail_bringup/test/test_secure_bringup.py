"""The secure bring-up (issue 12, item 3): every process in its enclave, bad keystores refused before any start.

No secure DDS runs here (our wheels' Fast DDS lacks the plugins:
tail_security/test/test_plugins.py): the tests check what each process is
given -- its ``--ros-args --enclave`` and the ``ROS_SECURITY_*`` environment
-- with process creation recorded instead of done, the middleware's plugin
check stood in for where a full ROS install would pass it, and the real
refusals (keystore, enclave, certificate, plugins) of the graph, the launch,
the main job and a node's main.
"""

import datetime
import shutil
import subprocess

import pytest

import tail_bringup.graph as graph_module
import tail_security.bringup as bringup_module
from tail_bringup.graph import ProcessGraph, node_specs, ros_args
from tail_bringup.graph_spec import ControllerSpec, GraphSpec, PlantSpec
from tail_bringup.launch_arguments import (RigLaunchArguments, launch_node_options, launch_nodes,
                                           launch_security)
from tail_bringup.main_job import MainJobSpec, run_main_job
from tail_bringup.recorded_run import Recording, monitor_enclave
from tail_common.errors import BagError
from tail_common.parameters import TAILS
from tail_common.security import FASTRTPS_NO_SECURITY_MESSAGE, KeystoreError, SecuritySupport
from tail_common.testing import installed_executable
from tail_excitation.generator_settings import GeneratorSettings
from tail_excitation.programs import program_from_mapping, write_program
from tail_security.bringup import Security
from tail_security.keystore import create_keystore

EXPECTED = {"right_controller": "/tail_rig/right_controller", "left_controller": "/tail_rig/left_controller",
            "excitation_generator": "/tail_rig/generator", "plant_simulator": "/tail_rig/plant"}
SECURITY_VARIABLES = ("ROS_SECURITY_ENABLE", "ROS_SECURITY_STRATEGY", "ROS_SECURITY_KEYSTORE",
                      "ROS_SECURITY_ENCLAVE_OVERRIDE")


@pytest.fixture(scope="module")
def keystore(tmp_path_factory):
    return create_keystore(tmp_path_factory.mktemp("keystore") / "ks")


@pytest.fixture(scope="module")
def program(tmp_path_factory):
    path = tmp_path_factory.mktemp("program") / "program.yaml"
    write_program(path, program_from_mapping({"output": "shaker", "steps": [
        {"kind": "sine", "amplitude_g": 1.0, "frequency_hz": 18.0, "duration_s": 1.0}]}))
    return path


def _graph(program):
    return GraphSpec(PlantSpec.from_parameters({"rig.seed": 1}), GeneratorSettings(program_file=str(program)),
                     {t: ControllerSpec({"law": "zero"}) for t in TAILS})


class _Started:
    """Stands in for subprocess.Popen: records what would be started, exits at once when stopped."""

    calls = []

    def __init__(self, argv, env=None, **kwargs):
        self.calls.append((list(argv), dict(env)))
        self.returncode = None

    def poll(self):
        return self.returncode

    def send_signal(self, sig):
        self.returncode = 0

    def wait(self, timeout=None):
        self.returncode = 0
        return 0

    def kill(self):
        self.returncode = -9


@pytest.fixture
def started(monkeypatch):
    _Started.calls = []
    monkeypatch.setattr(graph_module.subprocess, "Popen", _Started)
    return _Started.calls


@pytest.fixture
def plugins_present(monkeypatch):
    """What a full ROS install's check answers (the keystore checks stay real)."""
    monkeypatch.setattr(bringup_module, "security_support",
                        lambda: SecuritySupport(True, "rmw_fastrtps_cpp", "built with DDS-Security"))


def _enclave_of(argv):
    assert argv[1] == "--ros-args"
    return argv[argv.index("--enclave") + 1] if "--enclave" in argv else None


def test_every_rig_node_has_its_own_enclave_in_the_graph_and_the_launch_file(program):
    assert {n.name: n.enclave for n in node_specs(_graph(program))} == EXPECTED
    launched = launch_nodes(RigLaunchArguments(record=True, identification=True))
    enclaves = {n.name: n.enclave for n in launched}
    assert enclaves["bag_recorder"] == "/tail_rig/recorder" and enclaves["identification"] == "/tail_rig/identification"
    assert len(set(enclaves.values())) == len(enclaves)  # (no two processes share an identity)


def test_the_process_graph_runs_each_node_in_its_enclave_with_the_security_environment(
        program, keystore, started, plugins_present):
    env = {"PATH": "/usr/bin", "ROS_DOMAIN_ID": "9", "ROS_SECURITY_ENCLAVE_OVERRIDE": "/tail_rig/plant"}
    with ProcessGraph(_graph(program), env=env, security=Security(keystore)) as processes:
        assert set(processes.processes) == set(EXPECTED)
    assert len(started) == 4
    for argv, child_env in started:
        assert child_env["ROS_SECURITY_ENABLE"] == "true" and child_env["ROS_SECURITY_STRATEGY"] == "Enforce"
        assert child_env["ROS_SECURITY_KEYSTORE"] == str(keystore.absolute())
        assert "ROS_SECURITY_ENCLAVE_OVERRIDE" not in child_env  # (it would put every node in one enclave)
        assert child_env["ROS_DOMAIN_ID"] == "9" and child_env["PATH"] == "/usr/bin"
    by_executable = {argv[0].rsplit("/", 1)[-1] + (argv[argv.index("-r") + 1] if "-r" in argv else ""):
                     _enclave_of(argv) for argv, _ in started}
    assert by_executable == {"tail_controller__ns:=/right_tail": "/tail_rig/right_controller",
                             "tail_controller__ns:=/left_tail": "/tail_rig/left_controller",
                             "excitation_generator": "/tail_rig/generator", "plant_simulator": "/tail_rig/plant"}


def test_without_security_no_process_gets_an_enclave_or_security_variables(program, started):
    with ProcessGraph(_graph(program), env={"PATH": "/usr/bin"}):
        pass
    assert len(started) == 4
    assert all(_enclave_of(argv) is None and not set(SECURITY_VARIABLES) & set(env) for argv, env in started)
    assert ros_args({}, enclave="/tail_rig/plant") == ["--ros-args", "--enclave", "/tail_rig/plant"]


def _one_line(err):
    text = str(err)
    assert "\n" not in text
    return text


def test_the_process_graph_refuses_a_bad_keystore_before_starting_anything(program, keystore, tmp_path, started):
    with pytest.raises(KeystoreError) as err:
        ProcessGraph(_graph(program), security=Security(tmp_path / "none"))
    assert "does not exist; create one with: tail_keystore create DIR" in _one_line(err.value)
    partial = tmp_path / "partial"
    shutil.copytree(keystore, partial, symlinks=True)
    shutil.rmtree(partial / "enclaves" / "tail_rig" / "generator")
    with pytest.raises(KeystoreError, match="has no enclave /tail_rig/generator"):
        ProcessGraph(_graph(program), security=Security(partial))
    assert started == []
    if bringup_module.security_support().available:
        return  # (a full ROS install: a good keystore starts the graph)
    # A good keystore on our wheels: refused for the missing plugins, saying exactly that.
    with pytest.raises(KeystoreError) as err:
        ProcessGraph(_graph(program), security=Security(keystore))
    assert _one_line(err.value).startswith("cannot run the rig in its enclaves: the DDS-Security plugins are missing")
    assert started == []


def test_an_expired_keystore_is_refused_by_the_graph_the_launch_and_the_main_job_in_one_line(
        program, tmp_path, started, plugins_present):
    old = create_keystore(tmp_path / "old", days=10, now=datetime.datetime(2021, 3, 1, tzinfo=datetime.timezone.utc))
    with pytest.raises(KeystoreError) as err:
        ProcessGraph(_graph(program), security=Security(old))
    assert "expired on 2021-03-11 00:00 UTC" in _one_line(err.value)
    args = RigLaunchArguments(keystore=str(old))
    with pytest.raises(KeystoreError, match="expired on 2021-03-11"):
        launch_security(args, launch_nodes(args))
    out = tmp_path / "job"
    with pytest.raises(KeystoreError, match="expired on 2021-03-11"):
        run_main_job(MainJobSpec(output_dir=str(out), bag_dir=str(tmp_path / "bags"), keystore=str(old)))
    assert not out.exists() and started == []  # (checked before any work)


def test_the_launch_passes_each_node_its_enclave_and_the_main_job_runs_secured_nodes_in_processes(
        keystore, plugins_present):
    args = RigLaunchArguments(keystore=str(keystore), record=True)
    specs = launch_nodes(args)
    security = launch_security(args, specs)
    for spec in specs:
        options = launch_node_options(spec, security)
        assert options["ros_arguments"] == ["--enclave", spec.enclave]
        assert options["additional_env"] == {"ROS_SECURITY_ENABLE": "true", "ROS_SECURITY_STRATEGY": "Enforce",
                                             "ROS_SECURITY_KEYSTORE": str(keystore.absolute())}
    assert "ros_arguments" not in launch_node_options(specs[0]) and launch_security(RigLaunchArguments(), specs) is None
    assert MainJobSpec(keystore=str(keystore)).processes and not MainJobSpec().processes
    with pytest.raises(BagError, match="a secured recording runs every node in its own process"):
        Recording(keystore / "bag", 1.0, processes=False, security=Security(keystore))


def test_a_bridge_rig_runs_the_bridge_in_the_plant_enclave_the_arming_step_in_the_operators(
        program, keystore, tmp_path, started, plugins_present):
    from tail_common.access_policy import ENCLAVES
    from tail_common.topics import ARM_SERVICE

    spec = GraphSpec(PlantSpec.from_parameters({"rig.seed": 1}), GeneratorSettings(program_file=str(program)),
                     {t: ControllerSpec({"law": "zero"}) for t in TAILS}, rig="emulator")
    with ProcessGraph(spec, env={"PATH": "/usr/bin"}, security=Security(keystore)) as processes:
        assert set(processes.processes) == {"right_controller", "left_controller", "excitation_generator",
                                            "emulated_target", "rig_arming", "rig_bridge"}
    by_executable = {argv[0].rsplit("/", 1)[-1]: argv for argv, _ in started}
    assert _enclave_of(by_executable["tail_rig_bridge"]) == "/tail_rig/plant"
    assert _enclave_of(by_executable["tail_arm_rig"]) == "/tail_rig/operator"
    target = by_executable["tail_emulated_target"]
    assert "--ros-args" not in target and "--enclave" not in target  # (not a ROS node: no identity)
    for argv, env in started:
        assert env["ROS_SECURITY_ENABLE"] == "true" and env["ROS_SECURITY_KEYSTORE"] == str(keystore.absolute())
    # why the arming step's enclave is named: its node name is a tool's, in the monitor's enclave too, which
    # may not call /rig/arm; the operator's may, the plant's (the bridge's) serves it
    assert ARM_SERVICE in ENCLAVES["/tail_rig/operator"].call and ARM_SERVICE not in ENCLAVES["/tail_rig/monitor"].call
    assert ARM_SERVICE in ENCLAVES["/tail_rig/plant"].serve
    # the launch: the same enclaves; the target a plain process without one
    args = RigLaunchArguments(keystore=str(keystore), rig="emulator")
    nodes = launch_nodes(args)
    security = launch_security(args, nodes)
    options = {n.executable: launch_node_options(n, security) for n in nodes}
    assert options["tail_rig_bridge"]["ros_arguments"] == ["--enclave", "/tail_rig/plant"]
    assert options["tail_arm_rig"]["ros_arguments"] == ["--enclave", "/tail_rig/operator"]
    assert "ros_arguments" not in options["tail_emulated_target"] and "cmd" in options["tail_emulated_target"]
    # a keystore without the operator's enclave: refused in one line before anything starts
    started.clear()
    partial = tmp_path / "no_operator"
    shutil.copytree(keystore, partial, symlinks=True)
    shutil.rmtree(partial / "enclaves" / "tail_rig" / "operator")
    with pytest.raises(KeystoreError, match="has no enclave /tail_rig/operator"):
        ProcessGraph(spec, security=Security(partial))
    assert started == []


def test_the_main_job_through_the_bridge_runs_secured_and_its_monitor_may_disarm(keystore, program, plugins_present):
    from tail_common.access_policy import ENCLAVES
    from tail_common.topics import ARM_SERVICE

    spec = MainJobSpec(rig="emulator", keystore=str(keystore))
    assert spec.processes and spec.security.keystore == keystore.absolute()
    bridge_run = GraphSpec(PlantSpec.from_parameters({"rig.seed": 1}), GeneratorSettings(program_file=str(program)),
                           {t: ControllerSpec({"law": "zero"}) for t in TAILS}, rig="emulator")
    # the monitor disarms a run stopped early through /rig/arm: the operator's enclave may call it, the
    # monitor's may not; on the simulator the monitor only watches
    assert monitor_enclave(bridge_run) == "/tail_rig/operator" and ARM_SERVICE in ENCLAVES["/tail_rig/operator"].call
    assert monitor_enclave(_graph(program)) == "/tail_rig/monitor"
    assert ARM_SERVICE not in ENCLAVES["/tail_rig/monitor"].call


def _controller(env):
    p = subprocess.run([str(installed_executable("tail_controllers", "tail_controller")), "--ros-args", "-r",
                        "__ns:=/right_tail", "--enclave", "/tail_rig/right_controller"], env=env, capture_output=True,
                       text=True, timeout=60)
    return p.returncode, [line for line in p.stderr.splitlines() if line.strip()]


def test_a_node_main_refuses_a_missing_enclave_and_on_our_wheels_the_missing_plugins_in_one_line(keystore, tmp_path,
                                                                                                 ros_env):
    partial = tmp_path / "partial"
    shutil.copytree(keystore, partial, symlinks=True)
    shutil.rmtree(partial / "enclaves" / "tail_rig" / "right_controller")
    secure = {**ros_env, "ROS_SECURITY_ENABLE": "true", "ROS_SECURITY_STRATEGY": "Enforce"}
    code, lines = _controller({**secure, "ROS_SECURITY_KEYSTORE": str(partial)})
    assert code == 2 and len(lines) == 1, lines
    assert lines[0].startswith("[tail_controller] error: keystore ") and "has no enclave /tail_rig/right_controller" \
        in lines[0]
    if bringup_module.security_support().available:
        return  # (a full ROS install: the node would start in its enclave)
    code, lines = _controller({**secure, "ROS_SECURITY_KEYSTORE": str(keystore)})
    assert code == 2 and len(lines) == 1, lines
    assert lines[0].startswith("[tail_controller] error: cannot run in enclave /tail_rig/right_controller: the "
                               "DDS-Security plugins are missing") and FASTRTPS_NO_SECURITY_MESSAGE in lines[0]
