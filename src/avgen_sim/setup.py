from setuptools import find_packages, setup

package_name = "avgen_sim"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["data/*/*.json"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="AV-GeN maintainers",
    maintainer_email="maintainers@avgen.dev",
    description="Simulator core of AV-GeN.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "benchmark = avgen_sim.tools.benchmark:main",
            "goal_cues = avgen_sim.tools.goal_cues:main",
            "make_benchmark = avgen_sim.tools.make_benchmark:main",
            "render_audio = avgen_sim.tools.render_audio:main",
            "render_rir = avgen_sim.tools.render_rir:main",
            "show_scene = avgen_sim.tools.show_scene:main",
            "sim_node = avgen_sim.sim_node:main",
            "sounds = avgen_sim.tools.sounds:main",
        ],
    },
)
