from setuptools import find_packages, setup

package_name = "tail_identification"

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
        "Identification of the twin-tail model from bags or live runs: free decays, impact FRFs, force-"
        "response and coupling fits with 95 % intervals; the identification node and the identify_parameters "
        "command."
    ),
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "identify_parameters = tail_identification.cli.identify_parameters:main",
            "identification_node = tail_identification.identification_node:main",
        ],
    },
)
