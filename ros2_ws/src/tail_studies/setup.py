import glob

from setuptools import find_packages, setup

package_name = "tail_studies"

setup(
    name=package_name,
    version="0.2.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config/studies",
         glob.glob("config/studies/*.yaml") + glob.glob("config/studies/*.json")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Twin-tail testbed team",
    maintainer_email="testbed@example.org",
    description=(
        "Parameter studies at scale on Dask: grids and random designs over the model, the laws, the "
        "excitation and the seeds, measured per point (attractor class, steady amplitudes, voltage, power, "
        "identification estimates) into Parquet; basin maps, gain maps, interval coverage. dask, distributed,"
        " pandas and pyarrow come from requirements.txt."
    ),
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "run_study = tail_studies.cli.run_study:main",
        ],
    },
)
