"""Case files, output directories, sweeps, figures and provenance."""
