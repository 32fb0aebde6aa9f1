"""``python -m mine_o3d.view``: :mod:`mine_o3d.cli.view`."""

from .cli.view import main

if __name__ == "__main__":
    raise SystemExit(main())
