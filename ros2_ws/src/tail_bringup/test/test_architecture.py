"""The workspace's structure: who may import whom, no cycles, and the offline tools without ROS.

The import graph is read from the sources (every ``import`` and ``from ... import``, the ones inside
functions too), so a lazy import cannot hide a dependency.
"""

import ast
import json
import pathlib
import subprocess
import sys

import pytest

from tail_common.testing import repository_root

SRC = repository_root() / "ros2_ws" / "src"
PACKAGES = sorted(p.name for p in SRC.iterdir() if (p / "package.xml").is_file())
#: The packages a rig bridge runs beside, instead of the simulator: they must never import it.
SIMULATOR = "tail_plant_sim"
WITHOUT_SIMULATOR = ("tail_common", "tail_controllers", "tail_bags", "tail_identification", "tail_excitation",
                     "tail_rig_bridge")


def _modules() -> dict[str, pathlib.Path]:
    """Every module of every package: dotted name -> file."""
    out = {}
    for package in PACKAGES:
        for path in (SRC / package / package).rglob("*.py"):
            parts = path.relative_to(SRC / package).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = path
    return out


MODULES = _modules()


def _resolve(name: str) -> str | None:
    """The module ``name`` refers to (a name inside a module resolves to that module); None if not ours."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _imports(module: str) -> set[str]:
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[:len(anchor) - (node.level - 1)]
                base = ".".join(anchor + ([base] if base else []))
            names = [f"{base}.{alias.name}" for alias in node.names] + [base]
        else:
            continue
        for name in names:
            target = _resolve(name)
            if target is not None and target != module:
                found.add(target)
    return found


GRAPH = {m: _imports(m) for m in MODULES}


def _reachable(start: str) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        for target in GRAPH[todo.pop()]:
            if target not in seen:
                seen.add(target)
                todo.append(target)
    return seen


def test_the_graph_is_read_from_every_package():
    assert set(PACKAGES) >= {"tail_common", "tail_model", "tail_excitation", "tail_plant_sim", "tail_controllers",
                             "tail_studies", "tail_bags", "tail_identification", "tail_analysis", "tail_bringup"}
    # The walker sees relative, absolute and lazy imports: known edges of each kind.
    assert "tail_controllers.laws.base" in GRAPH["tail_controllers.laws.neural"]  # relative
    assert "tail_plant_sim.plant_node" in GRAPH["tail_bringup.graph"]  # absolute
    assert "tail_common.resources" in GRAPH["tail_common.parameters"]  # inside a function


@pytest.mark.parametrize("package", WITHOUT_SIMULATOR)
def test_no_module_of_the_rig_side_packages_reaches_the_simulator(package):
    for module in (m for m in MODULES if m.split(".")[0] == package):
        reached = sorted(m for m in _reachable(module) if m.split(".")[0] == SIMULATOR)
        assert not reached, f"{module} imports the simulator ({', '.join(reached)})"


def test_the_controllers_and_the_bags_import_only_the_contract():
    for module in MODULES:
        if module.split(".")[0] in ("tail_controllers", "tail_bags"):
            others = {m.split(".")[0] for m in _reachable(module)} - {module.split(".")[0], "tail_common"}
            assert not others, f"{module} reaches {sorted(others)}"


def test_the_rig_bridge_imports_only_the_contract_and_the_model():
    # Like the plant it replaces: the contract, and tail_model for the emulated target's simulated tails.
    assert any(m.split(".")[0] == "tail_rig_bridge" for m in MODULES)
    for module in MODULES:
        if module.split(".")[0] == "tail_rig_bridge":
            others = {m.split(".")[0] for m in _reachable(module)} - {"tail_rig_bridge", "tail_common", "tail_model"}
            assert not others, f"{module} reaches {sorted(others)}"


def test_no_import_cycle_between_modules_or_packages():
    # Tarjan's strongly connected components: a component of more than one module is a cycle.
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in GRAPH[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    sys.setrecursionlimit(10000)
    for v in GRAPH:
        if v not in index:
            visit(v)
    assert not cycles, cycles
    packages = {p: set() for p in PACKAGES}
    for module, targets in GRAPH.items():
        packages[module.split(".")[0]] |= {t.split(".")[0] for t in targets} - {module.split(".")[0]}
    done = set()

    def place(p, path=()):
        assert p not in path, f"package import cycle: {' -> '.join(path + (p,))}"
        if p not in done:
            for q in sorted(packages[p]):
                place(q, path + (p,))
            done.add(p)

    for p in PACKAGES:
        place(p)


def test_package_xml_declares_every_package_it_imports():
    for package in PACKAGES:
        declared = set()
        for line in (SRC / package / "package.xml").read_text().splitlines():
            line = line.strip()
            if line.startswith("<exec_depend>") or line.startswith("<depend>"):
                declared.add(line.split(">")[1].split("<")[0])
        used = {t.split(".")[0] for m, targets in GRAPH.items() if m.split(".")[0] == package for t in targets}
        missing = sorted(used - declared - {package})
        assert not missing, f"{package}/package.xml lacks exec_depend {missing}"


BLOCK_ROS = """
import importlib.abc, sys
class _NoRos(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name == "rclpy" or name.startswith(("rclpy.", "rcl_interfaces", "builtin_interfaces")):
            raise ImportError(f"{name} is blocked: this tool must run without ROS")
sys.meta_path.insert(0, _NoRos())
"""


def _run_without_ros(code: str, tmp_path, *args) -> subprocess.CompletedProcess:
    script = tmp_path / "without_ros.py"
    script.write_text(BLOCK_ROS + code)
    return subprocess.run([sys.executable, str(script), *args], capture_output=True, text=True, timeout=600,
                          cwd=tmp_path)


def test_the_offline_tools_import_and_run_without_ros(tmp_path):
    from tail_identification.testing import plan_bags

    bags = plan_bags("default")
    code = """
import json, sys
from tail_bags.cli.bag_info import main as bag_info
from tail_bags.reader import read_bag
from tail_identification.cli.identify_parameters import main as identify_parameters
from tail_analysis.cli.response_curves import main_curves
record = read_bag(sys.argv[1])
assert len(record.t_ns) > 1000
for command, argv in ((bag_info, [sys.argv[1]]),
                      (identify_parameters, [*sys.argv[1:4], "--output", "identified.yaml", "--no-check-response"]),
                      (main_curves, ["fig2_12", "--output-dir", "curves"])):
    try:
        code = command(argv)
    except SystemExit as exit:
        code = exit.code
    assert code in (0, None), (command, code)
blocked = [m for m in sys.modules if m == "rclpy" or m.startswith("rclpy.")]
print(json.dumps({"rclpy_modules": blocked}))
"""
    result = _run_without_ros(code, tmp_path, str(bags["clamped_right"]), str(bags["clamped_left"]),
                              str(bags["coupled"]))
    assert result.returncode == 0, result.stderr[-3000:]
    assert json.loads(result.stdout.strip().splitlines()[-1]) == {"rclpy_modules": []}
    assert (tmp_path / "identified.yaml").is_file() and list((tmp_path / "curves").glob("*.png"))
    # The block is real: a module that needs rclpy fails under it.
    failing = _run_without_ros("import tail_bags.recorder\n", tmp_path)
    assert failing.returncode != 0 and "must run without ROS" in failing.stderr
