"""The README's generated sections match the code, and its two set-up commands are what CI runs."""

import sys

from tail_common.testing import repository_root

ROOT = repository_root()


def test_node_reference_in_readme_is_current():
    sys.path.insert(0, str(ROOT / "scripts"))
    import node_reference

    body = (ROOT / "README.md").read_text()
    start = body.index(node_reference.BEGIN) + len(node_reference.BEGIN)
    end = body.index(node_reference.END)
    assert body[start:end].strip() == node_reference.reference().strip(), (
        "README node reference is stale: run python scripts/node_reference.py --write")
    start = body.index(node_reference.LAUNCH_BEGIN) + len(node_reference.LAUNCH_BEGIN)
    end = body.index(node_reference.LAUNCH_END)
    assert body[start:end].strip() == node_reference.launch_arguments().strip(), (
        "README launch arguments are stale: run python scripts/node_reference.py --write")


def test_readme_opens_with_the_two_commands_and_ci_runs_the_test_command():
    lines = (ROOT / "README.md").read_text().splitlines()
    block = lines[lines.index("```bash") + 1: lines.index("```bash") + 3]
    assert block[0].startswith("bash scripts/run_main_job.sh")
    assert block[1].startswith("bash scripts/run_tests.sh")
    assert "scripts/run_tests.sh" in (ROOT / ".ci" / "run").read_text()


def test_launch_file_and_process_graph_start_the_same_processes():
    from tail_bringup.graph import node_specs
    from tail_bringup.graph_spec import GraphSpec

    specs = node_specs(GraphSpec.from_parameters({"duration_s": 1.0}, {"program_file": "p.yaml"},
                                                 {"right": {"law": "zero"}, "left": None}))
    assert [(s.package, s.executable, s.namespace) for s in specs] == [
        ("tail_controllers", "tail_controller", "/right_tail"),
        ("tail_excitation", "excitation_generator", None),
        ("tail_plant_sim", "plant_simulator", None),  # the clock starts last
    ]
    assert [s.use_sim_time for s in specs] == [True, True, False]
    # The launch files start launch_arguments.launch_nodes, which is node_specs of the same GraphSpec.
    launch_args = (ROOT / "ros2_ws" / "src" / "tail_bringup" / "tail_bringup" / "launch_arguments.py").read_text()
    assert "specs = node_specs(rig_graph(args))" in launch_args


def test_the_main_job_command_runs_the_installed_main_job():
    import re

    from tail_common.testing import installed_executable

    script = (ROOT / "scripts" / "run_main_job.sh").read_text()
    package, name = re.search(r'exec "\$ROOT/ros2_ws/install/(\w+)/lib/\1/(\w+)"', script).groups()
    assert (package, name) == ("tail_bringup", "main_job")
    assert installed_executable(package, name).is_file()
