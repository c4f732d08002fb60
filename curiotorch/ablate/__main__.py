"""``python -m curiotorch.ablate`` (docs/ablate.md)."""

from curiotorch.ablate.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
