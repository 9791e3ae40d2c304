"""ament_python package bench_driver."""

from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "bench_driver"
FIRMWARE = "bench_driver/firmware/bench_due"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    # The protocol definition is read at import time by bench_driver.protocol.
    package_data={PACKAGE: ["protocol_spec.json"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml", "PROTOCOL.md"]),
        # Files only (a glob that also matches directories breaks setuptools).
        (
            "share/" + PACKAGE + "/firmware/bench_due",
            # Every tab of the sketch (.ino, .h): one Arduino sketch folder.
            sorted(str(p) for p in Path(FIRMWARE).glob("*") if p.suffix in (".ino", ".h")),
        ),
    ],
    install_requires=["setuptools", "pyserial"],
    zip_safe=False,
    maintainer="Doggo balance developers",
    maintainer_email="doggo-balance@example.org",
    description="Arduino Due driver of the 3-DoF vibration bench (pyserial), its firmware and the shared disturbance profiles.",
    license="MIT",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "bench_node = bench_driver.bench_node:main",
            "gen_firmware_header = bench_driver.gen_firmware_header:main",
        ],
    },
)
