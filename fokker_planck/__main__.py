"""``python -m fokker_planck``: the command line (:func:`fokker_planck.cli.main.main`)."""

if __name__ == "__main__":  # pragma: no cover - importing this module (e.g. to list modules) runs nothing
    import sys

    from fokker_planck.cli.main import main

    sys.exit(main())
