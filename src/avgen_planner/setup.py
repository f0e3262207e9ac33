from setuptools import find_packages, setup

package_name = "avgen_planner"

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
    description="Planner of AV-GeN.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "planner_node = avgen_planner.planner_node:main",
        ],
    },
)
