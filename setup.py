"""ament_python package regen_suspension (also pip-installable)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "regen_suspension"

# One console script per node (ros2/demos convention) plus the project CLI.
# The node table in regen_suspension/bringup.py names the same entry points.
CONSOLE_SCRIPTS = [
    "regen-suspension = regen_suspension.cli:console_main",
    "bag_logger = regen_suspension.nodes.bag_logger:main",
    "corner_controller = regen_suspension.nodes.corner_controller:main",
    "axle_ecu = regen_suspension.nodes.axle_ecu:main",
    "road_vehicle = regen_suspension.nodes.road_vehicle:main",
    "dashboard = regen_suspension.nodes.dashboard:main",
]

# The Python libraries the code imports (from PyPI; the ROS packages are package.xml's
# exec_depends, which also name these by rosdep key). test/unit/test_package_dependencies.py
# checks both lists against the imports.
INSTALL_REQUIRES = [
    "setuptools",
    "numpy",
    "scipy",
    "pyyaml",
    "matplotlib",
    "zstandard",
    "lz4",
    "rosbags",
    "pyarrow",
    "numba",
    "setproctitle",
]
# Optional: `study sweep --workers N` / `--scheduler` (a Dask cluster and its dashboard).
EXTRAS_REQUIRE = {"sweep": ["dask[distributed]", "bokeh"]}

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={PACKAGE: ["py.typed", "web/*"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
    ],
    install_requires=INSTALL_REQUIRES,
    extras_require=EXTRAS_REQUIRE,
    zip_safe=False,
    maintainer="regen_suspension developers",
    maintainer_email="dev@regen-suspension.org",
    description="Regenerative EHA shock absorbers: simulation, control, logging and analysis on ROS 2 Jazzy.",
    license="Apache-2.0",
    python_requires=">=3.11",
    entry_points={"console_scripts": CONSOLE_SCRIPTS},
)
