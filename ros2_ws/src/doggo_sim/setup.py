"""ament_python package doggo_sim."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "doggo_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob("config/*")),
        ("share/" + PACKAGE + "/launch", glob("launch/*.xml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Doggo balance developers",
    maintainer_email="doggo-balance@example.org",
    description="PyBullet simulation of Stanford Doggo on a 3-DoF vibrating bench: Gymnasium env, evaluation, SAC training and the sim node.",
    license="MIT",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "sim_node = doggo_sim.node.sim_node:main",
            "evaluate = doggo_sim.experiments.evaluate:main",
            "train = doggo_sim.learning.train:main",
            "sweep = doggo_sim.learning.sweep:main",
            "distill = doggo_sim.learning.distill:main",
            "pipeline = doggo_sim.learning.pipeline:main",
            "acceptance = doggo_sim.experiments.acceptance:main",
            "emulated_rig = doggo_sim.emulation.rig:main",
            "report = doggo_sim.experiments.report:main",
            "rig_table4 = doggo_sim.experiments.rig_table4:main",
            "train_posture_q = doggo_sim.experiments.posture_q:main",
            "analyze = doggo_sim.rig_data.analyze:main",
            "replay = doggo_sim.rig_data.replay:main",
            "identify = doggo_sim.rig_data.identify:main",
        ],
    },
)
