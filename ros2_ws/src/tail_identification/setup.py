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
        ("share/" + package_name + "/config/experiments", glob.glob("config/experiments/*.yaml")),
        ("share/" + package_name + "/config/studies", glob.glob("config/studies/*.yaml")),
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
            "bag_recorder = tail_identification.bag_recorder:main",
            "bag_player = tail_identification.bag_player:main",
            "bag_info = tail_identification.bag_reader:main",
            "run_experiment = tail_identification.experiment:main",
            "response_curves = tail_identification.response_curves:main_curves",
            "attractor_census = tail_identification.response_curves:main_census",
            "response_overlay = tail_identification.response_curves:main_overlay",
            "identify_parameters = tail_identification.identify_cli:main",
            "identification_node = tail_identification.identification_node:main",
            "run_study = tail_identification.study_cli:main",
        ],
    },
)
