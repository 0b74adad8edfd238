from setuptools import find_packages, setup

package_name = "tail_bags"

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
        "Recording and replay of the rig's experiments: crash-safe MCAP bag writer (rosbag2 layout), ROS-free"
        " reader, recorder and player nodes, bag metadata."
    ),
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "bag_recorder = tail_bags.recorder:main",
            "bag_player = tail_bags.player:main",
            "bag_info = tail_bags.cli.bag_info:main",
        ],
    },
)
