from glob import glob

from setuptools import find_packages, setup

package_name = "avgen_bringup"
# the node parameter files, the RViz 2 config and the Foxglove layout
config_files = sorted(glob("config/*.yaml") + glob("config/*.rviz") + glob("config/*.json"))

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", config_files),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="AV-GeN maintainers",
    maintainer_email="maintainers@avgen.dev",
    description="Bringup of AV-GeN.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "doctor = avgen_bringup.doctor:main",
            "stack = avgen_bringup.stack:main",
            "benchmark = avgen_bringup.benchmark:main",
            "kernels = avgen_bringup.kernels:main",
            "replay = avgen_bringup.replay:main",
            "navigator_node = avgen_bringup.navigator_node:main",
            "monitor = avgen_bringup.monitor:main",
            "memory_profile = avgen_bringup.memory_profile:main",
        ],
    },
)
