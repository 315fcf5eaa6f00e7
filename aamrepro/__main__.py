"""``python -m aamrepro COMMAND ...`` (and the ``aamrepro`` script): see
:mod:`aamrepro.orchestration.cli`. Portable numerics (:func:`aamrepro.numerics.apply`) are set
first, before any command loads numpy or torch."""

from collections.abc import Sequence

from aamrepro import numerics

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    """Apply portable numerics, then run the command line."""
    numerics.apply()
    from aamrepro.orchestration.cli import main as cli_main

    return cli_main(argv)


if __name__ == "__main__":
    raise SystemExit(main())
