"""ament_python package theodolite_comp (also pip-installable into a plain venv)."""

from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "theodolite_comp"
HERE = Path(__file__).parent

# Executables: the CLI plus the three nodes' `ros2 run` names (CONTRACT.md).
CONSOLE_SCRIPTS = [
    "theodolite-comp = theodolite_comp.cli:main",
    "fusion_node = theodolite_comp.nodes.fusion_node:main",
    "calibration_node = theodolite_comp.nodes.calibration_node:main",
    "compensation_node = theodolite_comp.nodes.compensation_node:main",
    "theodolite_comp_nodes = theodolite_comp.nodes.all_nodes:main",
]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    package_data={PACKAGE: ["py.typed"], f"{PACKAGE}.simulation": ["data/*"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (
            f"share/{PACKAGE}/config",
            sorted(str(p.relative_to(HERE)) for p in (HERE / "config").glob("*.yaml")),
        ),
        (f"share/{PACKAGE}/systemd", ["config/systemd/theodolite-comp.service"]),
        (
            f"share/{PACKAGE}/launch",
            sorted(str(p.relative_to(HERE)) for p in (HERE / "launch").glob("*.launch.*")),
        ),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="theodolite_comp developers",
    maintainer_email="theodolite-comp@example.invalid",
    description="Ship-attitude error regression and compensation for a shipboard theodolite",
    license="Apache-2.0",
    python_requires=">=3.11",
    entry_points={"console_scripts": CONSOLE_SCRIPTS},
)
