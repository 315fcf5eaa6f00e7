"""``python -m aamrepro COMMAND ...``: see :mod:`aamrepro.cli`."""

from aamrepro.cli import main

__all__ = ["main"]

if __name__ == "__main__":
    raise SystemExit(main())
