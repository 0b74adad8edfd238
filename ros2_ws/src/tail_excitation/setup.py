from setuptools import find_packages, setup

package_name = "tail_excitation"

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
        "Excitation programs (sines, sweeps, random input, plucks, hammer hits, controller events) and the "
        "excitation generator node that publishes them as segments."
    ),
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "excitation_generator = tail_excitation.generator_node:main",
        ],
    },
)
