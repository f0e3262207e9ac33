from setuptools import find_packages, setup

package_name = "avgen_policy"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["configs/*.yaml", "models/*.pt", "models/*.md", "models/*.json"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="AV-GeN maintainers",
    maintainer_email="maintainers@avgen.dev",
    description="Policies of AV-GeN.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "benchmark = avgen_policy.tools.benchmark:main",
            "ship_model = avgen_policy.tools.ship_model:main",
            "evaluate = avgen_policy.tools.evaluate:main",
            "learning_curves = avgen_policy.tools.learning_curves:main",
            "network_benchmark = avgen_policy.tools.network_benchmark:main",
            "localisation_probe = avgen_policy.tools.localisation_probe:main",
            "stop_diagnostics = avgen_policy.tools.stop_diagnostics:main",
            "policy_node = avgen_policy.policy_node:main",
            "train = avgen_policy.tools.train:main",
        ],
    },
)
