"""gcf: GContextFormer training (torch). The scene contract itself lives in `gcf_rt`."""
from gcf_rt.version import __version__

__all__ = ["__version__"]
