import glob

from setuptools import setup

package_name = "tail_plant_sim"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob.glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Twin-tail testbed team",
    maintainer_email="testbed@example.org",
    description="Simulated twin-tail rig of the 1/16-scale F-15 model: plant simulator and excitation generator nodes, ROS-free model, sensors and excitation programs.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "plant_simulator = tail_plant_sim.plant_node:main",
            "excitation_generator = tail_plant_sim.excitation_node:main",
        ],
    },
)
