"""``python -m fokker_planck``: the command line (:func:`fokker_planck.cli.main`)."""

if __name__ == "__main__":  # pragma: no cover - importing this module (e.g. to list modules) runs nothing
    import sys

    from fokker_planck.cli import main

    sys.exit(main())
