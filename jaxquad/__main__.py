"""``python -m jaxquad`` runs the command line."""

from jaxquad.cli import entry

entry()
