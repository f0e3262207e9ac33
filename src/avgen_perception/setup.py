from setuptools import find_packages, setup

package_name = "avgen_perception"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="AV-GeN maintainers",
    maintainer_email="maintainers@avgen.dev",
    description="Perception of AV-GeN.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "acoustic_node = avgen_perception.acoustic_node:main",
            "occupancy_node = avgen_perception.occupancy_node:main",
        ],
    },
)
