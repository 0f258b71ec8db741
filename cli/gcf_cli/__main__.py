"""``python -m gcf_cli`` runs the ``gcf`` command line (torchrun and the studies use this entry)."""
from gcf_cli import main

main()
