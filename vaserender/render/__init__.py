"""Images of vases.

``studio`` reads studios and quality presets (plain data, renderer-neutral);
``mitsuba`` is the only module that imports Mitsuba; ``output`` owns image names and
seeds; ``pipeline`` is the one path from vases to files on disk, used by ``render``,
the farm and ``bench render``; ``images`` writes PNG and EXR files.
"""
