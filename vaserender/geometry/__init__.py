"""Meshes of a vase: the render skin and the printable solid (``mesh``), and the
checks a printable mesh must pass (``checks``)."""
