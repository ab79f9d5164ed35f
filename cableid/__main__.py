"""``python -m cableid`` runs the command line."""

from cableid.cli import main

main()
