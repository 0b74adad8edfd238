import glob

from setuptools import find_packages, setup

package_name = "tail_analysis"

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
        "Offline analysis and design on the model: modulation equations, continuation and bifurcations, "
        "attractor census, closed-loop batch studies, sweep summaries, neurocontroller training."
    ),
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "response_curves = tail_analysis.cli.response_curves:main_curves",
            "attractor_census = tail_analysis.cli.response_curves:main_census",
            "response_overlay = tail_analysis.cli.response_curves:main_overlay",
            "train_neurocontroller = tail_analysis.cli.train_neurocontroller:main",
        ],
    },
)
