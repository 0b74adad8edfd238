import glob

from setuptools import setup

package_name = "tail_controllers"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob.glob("config/*.yaml") + glob.glob("config/*.json")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Twin-tail testbed team",
    maintainer_email="testbed@example.org",
    description="Per-tail controller node of the twin-tail testbed and its ROS-free control laws.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "tail_controller = tail_controllers.controller_node:main",
            "train_neurocontroller = tail_controllers.train_neurocontroller:main",
        ],
    },
)
