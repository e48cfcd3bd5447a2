"""What the commands share: usage errors, option values, progress on stderr, a run's case and output."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Sequence

from fokker_planck.errors import FokkerPlanckError, SolverError
from fokker_planck.io.progress import duration as _duration

if TYPE_CHECKING:  # (the case and output modules load numpy: imported where a command runs)
    from fokker_planck.io.cases import Case
    from fokker_planck.io.files import OutputDirectory

__all__ = ["UsageError", "law_failure", "refuse_ac"]


class UsageError(Exception):
    """A command-line mistake: exit status 2."""


class _Progress:
    """A one-line progress bar on stderr, only when stderr is a terminal."""

    def __init__(self, label: str, enabled: bool | None = None) -> None:
        self.label = label
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self._start = None
        self._last = -1.0

    def __call__(self, done: float, total: float) -> None:
        if not self.enabled:
            return
        import time

        now = time.monotonic()
        if self._start is None:
            self._start = now
        frac = min(1.0, done / total) if total else 1.0
        if frac < 1.0 and now - self._last < 0.2:  # at most 5 redraws a second
            return
        self._last = now
        elapsed = now - self._start
        eta = f", ETA {_duration(elapsed * (1 - frac) / frac)}" if 0 < frac < 1 and elapsed > 0.5 else ""
        bar = "#" * int(30 * frac)
        print(f"\r{self.label} [{bar:<30}] {100 * frac:5.1f}% elapsed {_duration(elapsed)}{eta}   ", end="", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.enabled:
            print(file=sys.stderr)


#: dest -> (section, key, kind of value); kinds: "int", "float", "str", "lmax" (an int or "auto")
_OVERRIDES = {
    "lmax": ("solver", "lmax", "lmax"),
    "method": ("solver", "method", "str"),
    "theta": ("dissipation", "theta", "float"),
    "sigma": ("noise", "sigma", "float"),
    "radius": ("system", "radius", "float"),
    "t_end": ("time", "t_end", "float"),
    "particles": ("monte-carlo", "particles", "int"),
    "mc_dt": ("monte-carlo", "dt", "float"),
    "mc_t_end": ("monte-carlo", "t_end", "float"),
    "seed": ("monte-carlo", "seed", "int"),
    "scheme": ("monte-carlo", "scheme", "str"),
}
_FLAGS = {"t_end": "--t-end", "mc_dt": "--dt", "mc_t_end": "--t-end"}
_METAVAR = {"int": "N", "float": "X", "str": "NAME", "lmax": "N|auto"}


def _flag(dest: str) -> str:
    return _FLAGS.get(dest, "--" + dest)


def _option_value(flag: str, text: str, kind: str):
    """The value of an option as typed; a number that does not parse is blamed on the option."""
    if kind == "str" or (kind == "lmax" and text == "auto"):
        return text
    try:
        if kind == "float":
            return float(text)
        try:
            return int(text)
        except ValueError:
            v = float(text)  # 1e5 particles
            if v.is_integer():
                return int(v)
    except (ValueError, OverflowError):
        pass
    expected = {"float": "a number", "int": "an integer", "lmax": 'an integer or "auto"'}[kind]
    raise UsageError(f"{flag} {text}: expected {expected}")


def _given_options(args) -> dict[str, str]:
    """dest -> the text typed, for the override options given."""
    return {k: getattr(args, k) for k in _OVERRIDES if getattr(args, k, None) is not None}


# -- the case and output of a run --------------------------------------------------------
def _case(path: str, args) -> Case:
    """The case file at ``path`` with the override options of ``args`` applied."""
    from fokker_planck.io.cases import apply_overrides, load_case

    case = load_case(path)
    over, labels = {}, {}
    for k, text in _given_options(args).items():
        sec, key, kind = _OVERRIDES[k]
        over[(sec, key)] = _option_value(_flag(k), text, kind)
        labels[(sec, key)] = f"{_flag(k)} {text}"
    return apply_overrides(case, over, options=labels)


def law_failure(case: Case, exc: FokkerPlanckError) -> FokkerPlanckError:
    """``exc``, a failure of the exact Gibbs law exp(-βh)/Z (its message names beta), blamed on the
    case keys that set β and h: a magnet's own SI keys (a magnet case never sets β), else [noise]
    sigma and [dissipation] theta.  The same class (a SolverError stays a numerical failure)."""
    text = str(exc)
    if "beta" not in text:
        return exc
    magnet = case.magnet
    if magnet is not None:  # its law is exp(-E/kT): E/kT from the magnet's own keys
        given = case.raw.get("system") or {}
        names = ("k1", "k2", "tensor", "volume", "saturation_magnetisation", "field", "temperature")
        keys = ", ".join(k for k in names if k in given)
        why = ("its peak is too narrow for the cubature of its normaliser" if "out of reach" in text
               else text.split("; expected")[0])
        return SolverError(
            f"{case.source}: the magnet's Gibbs law exp(-E/kT) is out of reach ({why}): anisotropy "
            f"energy K V/kT = {magnet.anisotropy_kT:.4g}, Zeeman energy mu|B|/kT = "
            f"{magnet.zeeman_kT:.4g}; expected smaller energies against kT: change [system] {keys}")
    if case.system.dissipation.form != "noise-matched":
        text = text.replace("beta", "beta = 2 theta / sigma^2", 1)
    blamed = case.blame(type(exc)(text), ("noise", "sigma"), ("dissipation", "theta"))
    return SolverError(str(blamed)) if isinstance(exc, SolverError) else blamed


def refuse_ac(case, command: str) -> None:
    """A UsageError when a magnet case has an AC field and ``command`` works with a static field only."""
    if case.ac_field is None:
        return
    raise UsageError(f"{case.origin('system', 'ac_amplitude')}: '{command}' works with the static field only and cannot honour the case's "
                     "AC field ([system] ac_*); use 'fokker-planck magnet CASE --out DIR' (its periodic state; --ac B1:F to change it), "
                     "'fokker-planck sample' or 'fokker-planck validate' with [validation] kind = \"magnet-ac\", or remove the ac_* keys")


def _output(args, inputs: Sequence[str]) -> OutputDirectory:
    """The output directory of a run, checked now (nothing is created until the run writes)."""
    from fokker_planck.io.files import OutputDirectory

    return OutputDirectory(args.out, force=args.force, command=args.argv, inputs=inputs, label="--out")


def _figure_formats(args) -> tuple[str, ...]:
    """The formats of --format (png by default), or a usage error naming the option."""
    from fokker_planck.io.plotting import FORMATS

    text = getattr(args, "formats", None) or "png"
    formats = tuple(dict.fromkeys(f.strip().lower() for f in text.split(",") if f.strip()))
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        raise UsageError(f"--format {text}: expected formats among {', '.join(FORMATS)}, separated by commas")
    return formats
