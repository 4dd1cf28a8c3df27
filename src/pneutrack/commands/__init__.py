"""Subcommands of the ``pneutrack`` CLI, one module each (see :mod:`pneutrack.cli`)."""
