"""gcf: GContextFormer training (torch). The scene contract itself lives in `gcf_rt`."""
__version__ = "0.1.0"
