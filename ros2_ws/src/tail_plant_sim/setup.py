from setuptools import find_packages, setup

package_name = "tail_plant_sim"

setup(
    name=package_name,
    version="0.2.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Twin-tail testbed team",
    maintainer_email="testbed@example.org",
    description=(
        "The plant simulator node: the simulated twin-tail rig (tail_model's rig core) publishing what a real"
        " rig publishes, in lockstep or real time."
    ),
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "plant_simulator = tail_plant_sim.plant_node:main",
        ],
    },
)
