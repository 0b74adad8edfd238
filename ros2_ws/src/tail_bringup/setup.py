import glob

from setuptools import find_packages, setup

package_name = "tail_bringup"

setup(
    name=package_name,
    version="0.2.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config",
         glob.glob("config/*.yaml") + glob.glob("config/*.json")),
        ("share/" + package_name + "/config/experiments",
         glob.glob("config/experiments/*.yaml") + glob.glob("config/experiments/*.json")),
        ("share/" + package_name + "/config/cbc", glob.glob("config/cbc/*.yaml")),
        ("share/" + package_name + "/launch", glob.glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Twin-tail testbed team",
    maintainer_email="testbed@example.org",
    description=(
        "Bring-up of the twin-tail rig's node graph: typed graph specs, in-process and multi-process graphs, "
        "recorded runs, experiments and their presets, the main job and launch files."
    ),
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "main_job = tail_bringup.cli.main_job:main",
            "run_experiment = tail_bringup.cli.run_experiment:main",
            "cbc_s_curve = tail_bringup.cli.cbc_s_curve:main",
        ],
    },
)
