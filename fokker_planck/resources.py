"""What a run would need, checked before it starts: memory against what the machine has."""

from __future__ import annotations

import os

from fokker_planck.errors import InvalidParameterError

__all__ = ["available_memory_bytes", "require_memory", "format_bytes", "usable_cores"]


def available_memory_bytes() -> int:
    """Memory the system can give a new allocation now (MemAvailable), else total physical memory."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 1 << 62  # unknown: do not refuse


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity; os.cpu_count() where that is unknown)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def format_bytes(n: float) -> str:
    """A byte count for a reader, in binary units: 512 B, 3.5 KiB, 1.2 GiB."""
    for unit, size in (("TiB", 1 << 40), ("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{int(n)} B"


def require_memory(what: str, need: float, *, hint: str) -> None:
    """Refuse (InvalidParameterError) a run that needs more memory than is available."""
    have = available_memory_bytes()
    if need > have:
        raise InvalidParameterError(f"{what} needs about {format_bytes(need)} of memory, more than the {format_bytes(have)} available; {hint}")
