"""``python -m vaserender.cli``: the same as the ``vaserender`` command."""

from vaserender.cli import main

main()
