import glob

from setuptools import find_packages, setup

package_name = "tail_common"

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
        "The twin-tail testbed's contract: plant parameters, acquisition, rig description, segments, topics, "
        "errors, run record and signal fits; its ros submodule holds QoS, parameter declaration, the node "
        "main and the live collector."
    ),
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
        ],
    },
)
