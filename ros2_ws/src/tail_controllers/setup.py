import glob

from setuptools import find_packages, setup

package_name = "tail_controllers"

setup(
    name=package_name,
    version="0.2.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config",
         glob.glob("config/*.yaml") + glob.glob("config/*.json")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Twin-tail testbed team",
    maintainer_email="testbed@example.org",
    description=(
        "Per-tail controller node of the twin-tail testbed and its ROS-free control laws, estimators and "
        "safety layer."
    ),
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "tail_controller = tail_controllers.controller_node:main",
            "cbc_driver = tail_controllers.cbc_driver_node:main",
        ],
    },
)
