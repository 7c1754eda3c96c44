"""The benchmarks behind the performance and diversity goals (``vaserender bench``):
``core`` (measures, evolution), ``render`` (presets against noise-free references),
``metrics`` (the image metrics they share), ``cycles`` and ``cycles_worker`` (Blender
Cycles in a matched scene), ``farm``, ``diversity`` (MAP-Elites against the GA), ``fidelity`` (SPEC §10's published facts,
``vaserender reproduce``)."""
