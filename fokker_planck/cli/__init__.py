"""The command line: ``fokker-planck COMMAND`` (a thin layer over the library)."""
