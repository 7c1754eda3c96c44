"""Surveys and preference learning (SPEC §8–9).

``design`` makes balanced and adaptive trials (drawing with ``prng``, the session
generator the web page shares), ``protocol`` scores choices and
simulates the original's protocol, ``fit`` turns choices into strengths and weights,
``ingest`` validates response files, ``kit_print`` and ``kit_web`` write survey
kits, ``plots`` draws the figures. ``design``, ``protocol`` and ``fit`` do no I/O.
"""

#: Items shown in one trial, and their screen or paper positions.
TRIAL_SIZE = 4
POSITIONS = ("A", "B", "C", "D")
