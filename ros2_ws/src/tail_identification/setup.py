import glob

from setuptools import setup

package_name = "tail_identification"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob.glob("config/*.yaml")),
        ("share/" + package_name + "/launch", glob.glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Twin-tail testbed team",
    maintainer_email="testbed@example.org",
    description="Identification, analysis, experiment running and bag tools of the twin-tail testbed; the main job.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "main_job = tail_identification.main_job:main",
        ],
    },
)
