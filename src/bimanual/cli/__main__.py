"""``python -m bimanual.cli``: the console script ``bimanual``."""

from . import main

main()
