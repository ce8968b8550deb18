from glob import glob

from setuptools import find_packages, setup

package_name = "trajectory_server"

setup(
    name=package_name,
    version="0.1.0",
    # interfaces/ holds control_msgs definitions that only run.py builds (into a pip venv); a ROS
    # install has the real control_msgs, which they must not shadow.
    packages=find_packages(exclude=["test", "bench", "interfaces", "interfaces.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="trajectory_server developers",
    maintainer_email="trajectory-server@example.com",
    description="Smooth, limit-respecting joint trajectories streamed as JointState setpoints.",
    license="Apache-2.0",
    python_requires=">=3.11",
    entry_points={"console_scripts": ["trajectory_server = trajectory_server.cli:main"]},
)
