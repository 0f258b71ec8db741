"""The project's one version: ``gcf_rt/VERSION``, which both pyprojects, CMake and the C++
header read too, so that `gcf --version`, `gcf-rt --version` and `gcf_predict --version` agree."""
from importlib import resources

__version__ = resources.files("gcf_rt").joinpath("VERSION").read_text().strip()
