"""Datasets: a job and its items (``job``, ``jobfile``), the vases of its sources
(``sources``), the farm that renders items (``farm``, ``sidecars``), the driver
(``build``), the rows (``tables``), the output formats (``formats``), compaction
(``compact``), the card (``card``) and ``verify``."""
