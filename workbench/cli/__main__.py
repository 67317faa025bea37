"""``python -m workbench.cli``: the command line (signals are handled in :func:`main`)."""

from . import entry

entry()
