"""``python -m windcli``: the same command line as the installed ``windcli`` script."""

from windcli.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
