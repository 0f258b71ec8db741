"""The research around the product: the accuracy study, the form and cost studies, diagnostics
and the fine-tuning study (run from the repository root as ``python -m studies.<name>``)."""
