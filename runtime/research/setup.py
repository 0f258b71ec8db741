"""What pyproject.toml cannot say statically: the version is gcf-rt's (runtime/src/gcf_rt/VERSION,
the project's single version source), and it requires the gcf-rt of that version, whose registry
names the models this package holds."""
from pathlib import Path

from setuptools import setup

VERSION = (Path(__file__).parents[1] / "src" / "gcf_rt" / "VERSION").read_text().strip()

setup(version=VERSION, install_requires=[f"gcf-rt=={VERSION}"])
