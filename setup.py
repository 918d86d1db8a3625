"""ament_python packaging for ddmr_formation_ros (colcon build and pip install alike)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "ddmr_formation_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml"))),
        (f"share/{PACKAGE}/config/foxglove", sorted(glob("config/foxglove/*.json"))),
    ],
    # The ROS 2 wheels (rclpy, message packages) are deliberately not listed: on a real ROS
    # install colcon must use the system rclpy; in the venv the Makefile installs them.
    install_requires=[
        "setuptools",
        "numpy",
        "scipy",
        "matplotlib",
        "pillow",
        "pyyaml",
        "rosbags",
        "mcap",
        "mcap-ros2-support",
        "foxglove-sdk",
    ],
    # Optional: ``ddmr-formation sweep`` runs on Dask (pip install .[sweep]);
    # ``ddmr-formation export --tidy`` also writes Parquet with pyarrow (pip install .[parquet]).
    extras_require={"sweep": ["dask", "distributed"], "parquet": ["pyarrow"]},
    python_requires=">=3.11",
    zip_safe=True,
    maintainer="ddmr_formation_ros maintainers",
    maintainer_email="maintainer@example.com",
    description="Differential-drive robots in formation on ROS 2 Jazzy",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "ddmr-formation = ddmr_formation_ros.cli.main:main",
            "plant_node = ddmr_formation_ros.nodes.plant_node:main",
            "ctc_controller_node = ddmr_formation_ros.nodes.ctc_controller_node:main",
            "formation_planner_node = ddmr_formation_ros.nodes.formation_planner_node:main",
            "bag_recorder_node = ddmr_formation_ros.nodes.bag_recorder_node:main",
            "bag_player_node = ddmr_formation_ros.nodes.bag_player_node:main",
            "view_node = ddmr_formation_ros.view.node:main",
        ],
    },
)
