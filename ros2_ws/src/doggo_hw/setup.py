"""ament_python package doggo_hw."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "doggo_hw"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob("config/*")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Doggo balance developers",
    maintainer_email="doggo-balance@example.org",
    description="Hardware drivers for the real Doggo: MPU9250 IMU node (smbus2) and ODrive V3.5 joint bridge, with device emulators.",
    license="MIT",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "imu_node = doggo_hw.imu_node:main",
            "odrive_node = doggo_hw.odrive_node:main",
            "calibrate_imu = doggo_hw.calibrate_imu:main",
            "level_imu = doggo_hw.level_imu:main",
            "odrive_setup = doggo_hw.odrive_setup:main",
        ],
    },
)
