"""``python -m aamrepro COMMAND ...``: see :mod:`aamrepro.study.cli`."""

from aamrepro.study.cli import main

__all__ = ["main"]

if __name__ == "__main__":
    raise SystemExit(main())
