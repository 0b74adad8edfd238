from setuptools import find_packages, setup

package_name = "tail_rig_bridge"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", ["config/calibration.yaml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Twin-tail testbed team",
    maintainer_email="testbed@example.org",
    description=(
        "The rig bridge: the graph on a real rig through a real-time target (UDP wire protocol, calibration,"
        " safety), and an emulated target running the simulated tails behind the same protocol."
    ),
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "tail_rig_bridge = tail_rig_bridge.bridge_node:main",
            "tail_emulated_target = tail_rig_bridge.emulated_target:main",
            "tail_arm_rig = tail_rig_bridge.cli.arm_rig:main",
        ],
    },
)
