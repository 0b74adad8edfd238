from setuptools import find_packages, setup

package_name = "tail_security"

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
        "DDS-Security for the rig's graph (SROS2 layout): the keystore command, keystore checks, the plugin check "
        "and the secure bring-up's environment."
    ),
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "tail_keystore = tail_security.cli.keystore:main",
        ],
    },
)
