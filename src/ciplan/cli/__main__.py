"""``python -m ciplan.cli``: the same as the ``ciplan`` command."""

from ciplan.cli import main

main()
