"""``python -m encircle``: the same command line as ``encircle`` (:func:`encircle.cli.console`)."""

from encircle.cli import console

__all__: list[str] = []

if __name__ == "__main__":
    console()
