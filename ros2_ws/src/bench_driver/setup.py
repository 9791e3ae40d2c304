"""ament_python package bench_driver."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "bench_driver"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/firmware", glob("firmware/**/*", recursive=True)),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Doggo balance developers",
    maintainer_email="doggo-balance@example.org",
    description="Arduino Due driver of the 3-DoF vibration bench (pyserial), its firmware and the shared disturbance profiles.",
    license="MIT",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "bench_node = bench_driver.bench_node:main",
        ],
    },
)
