"""The research-use models of gcf-rt (``pedestrian``, ``pedestrian-large``): data only, found
through ``gcf_rt.registry``. Their terms are in MODEL_LICENSES.md."""
