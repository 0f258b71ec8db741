"""``python -m gcf_train`` runs the ``gcf`` command line (torchrun uses this entry)."""
from gcf_train.cli import app

app(prog_name="gcf")
