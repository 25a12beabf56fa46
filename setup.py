"""Package list only (the rest is in pyproject.toml): the library ``wetcloth*`` and the web app.

The app lives in the folder ``app/`` and is installed as ``wetcloth_app``, a
name that cannot collide with another project's ``app``; setuptools'
``packages.find`` in pyproject.toml cannot rename a folder, ``package_dir`` can.
"""

from setuptools import find_packages, setup

setup(
    packages=find_packages(include=["wetcloth", "wetcloth.*"]) + ["wetcloth_app"],
    package_dir={"wetcloth_app": "app"},
)
