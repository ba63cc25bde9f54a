"""``python -m encircle``: the same command line as ``encircle`` (:func:`encircle.cli.main`)."""

import sys

from .cli import main

__all__: list[str] = []

if __name__ == "__main__":
    sys.exit(main())
