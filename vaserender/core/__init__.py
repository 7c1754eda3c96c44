"""The pure NumPy core: batch-first arrays in, arrays out, no I/O (SPEC §1–6).

``genotype`` (the genes and breaks, flip, validation) → ``profile`` (the 50-node
outline, the embryology) → ``points`` (characteristic points) → ``measures`` (the nine
raw measures, ``MEASURE_VERSION``) → ``scores`` (weights, standardisation, style and
orientation scores, the radius rule). ``evaluate`` runs that chain once for a batch
and holds both views of each vase; everything that scores a vase goes through it.
``calibration`` draws the sample behind the shipped standardisation table.
"""
