"""ament_python package doggo_policy."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "doggo_policy"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/launch", glob("launch/*.xml")),
        ("share/" + PACKAGE + "/policies", glob("policies/*")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Doggo balance developers",
    maintainer_email="doggo-balance@example.org",
    description="Robot contract, TorchScript SAC balance policy node, tilt monitor and recorder for Stanford Doggo.",
    license="MIT",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "balance = doggo_policy.balance_node:main",
            "tilt_monitor = doggo_policy.tilt_monitor:main",
            "record = doggo_policy.recorder:main",
        ],
    },
)
