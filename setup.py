"""Python package of segue, installed by catkin_python_setup()."""
from setuptools import find_packages, setup

from catkin_pkg.python_setup import generate_distutils_setup

setup(
    **generate_distutils_setup(
        packages=find_packages(include=["segue", "segue.*"]),
        package_dir={"": "."},
        # ROS Noetic's Ubuntu 20.04 ships Python 3.8 (checked by `make test`: scripts/check_py38.sh)
        python_requires=">=3.8",
        package_data={"segue": ["data/*", "data/**/*", "sim/worlds/*", "sim/worlds/**/*",
                                "sim/data/*"]},
    )
)
