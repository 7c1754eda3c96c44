"""Searching genotype space: the original GA (``ga``), MAP-Elites (``map_elites``),
the difference ``D`` and diverse selection (``diversity``, ``spanning``), and ``runs``,
which wraps a GA or MAP-Elites run with the record a command writes."""
