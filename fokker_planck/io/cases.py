"""Case files: one TOML file describes one problem for the solver, the sampler and the validation.

Every key has a default (:data:`SCHEMA`, which is also the documentation printed by
``fokker-planck --help``) and unknown keys are errors.  Values are checked here, so a
bad file fails with one line naming the key, the value and what was expected; a value given
on the command line is blamed on its option (``--theta -1: expected a number >= 0``).  A key
that does not apply to the case (``matrix`` without ``kind = "quadratic"``, ``chi`` for a
rigid body, ...) is an error, decided by whether the key was given, not by its value.

Layout (all sections optional)::

    [system]       kind, inertia, moments, matrix, field, radius, radii, chi, mg, casimir;
                   magnet: anisotropy, k1, k2, axis, axes, tensor, volume, saturation_magnetisation,
                   temperature, damping, field [T], gyromagnetic_ratio, ac_amplitude [T],
                   ac_angular_frequency [rad/s], ac_direction, ac_sine_direction
    [noise]        sigma | vectors, eta
    [dissipation]  theta, form
    [initial]      kind, mean, kappa
    [solver]       lmax, tol, method, dt
    [time]         t_end, steady, steady_tol, snapshots, outputs
    [monte-carlo]  particles, dt, seed, scheme, t_end, burn_in, block, workers
    [validation]   kind, degree, bins, times, record_every, quick = {...}, full = {...};
                   magnet-ac / magnet-transient: probe, start, periods, records_per_period, harmonics
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fokker_planck.errors import CaseError, FokkerPlanckError, SolverError
from fokker_planck.systems.model import Dissipation, HeavyTop, Model, Noise, QuadraticHamiltonian, rigid_body
from fokker_planck.schema import (BOOLEAN, LMAX_VALUE, MATRIX, MATRIX3, NON_NEGATIVE, NUMBER, POSITIVE, POSITIVE_INT, SCHEMA, TIMES, VECTOR, VECTOR3, VECTORS,
                      VECTORS3, HEAVY_TOP_CASIMIRS, SO4_CASIMIRS, schema_text)
from fokker_planck.systems.registry import system_kind

__all__ = ["CaseError", "Case", "Option", "load_case", "parse_case", "SCHEMA", "apply_overrides", "schema_text", "APPLIES_TO"]


#: integers beyond this are refused before anything is sized by them
_INT_LIMIT = 2**63


class Option(str):
    """Where a value came from when it was given on the command line: the option and its text
    as typed (``"--theta -1"``); a message names it instead of ``file: [section] key = value``."""


def _fail(where: str, value, expected: str):
    raise CaseError(f"{where}: expected {expected}" if isinstance(where, Option) else f"{where} = {value!r}: expected {expected}")


def _check(where: str, value, expected):
    if isinstance(expected, tuple):
        if value not in expected:
            _fail(where, value, "one of " + ", ".join(map(str, expected)))
        return value
    if expected == "table":
        if not isinstance(value, dict):
            _fail(where, value, "a table")
        return value
    if expected == BOOLEAN:
        if not isinstance(value, bool):
            _fail(where, value, "true or false")
        return value
    if expected in (NUMBER, POSITIVE, NON_NEGATIVE):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            _fail(where, value, f"a finite {expected}")
        if expected == POSITIVE and value <= 0:
            _fail(where, value, "a number > 0")
        if expected == NON_NEGATIVE and value < 0:
            _fail(where, value, "a number >= 0")
        return float(value)
    if expected == POSITIVE_INT:
        if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
            _fail(where, value, "a positive integer")
        if value >= _INT_LIMIT:
            _fail(where, value, "a positive integer below 2^63")
        return int(value)
    if expected == LMAX_VALUE:
        if value == "auto":
            return value
        if isinstance(value, str):
            _fail(where, value, 'a positive integer or "auto"')
        return _check(where, value, POSITIVE_INT)
    if expected == VECTOR3:
        if not (isinstance(value, list) and len(value) == 3 and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)):
            _fail(where, value, "a list of 3 finite numbers")
        return [float(v) for v in value]
    if expected == MATRIX3:
        if not (isinstance(value, list) and len(value) == 3):
            _fail(where, value, "a 3x3 matrix (list of 3 rows)")
        return [_check(f"{where}[{i}]", row, VECTOR3) for i, row in enumerate(value)]
    if expected == VECTORS3:
        if not (isinstance(value, list) and len(value) >= 1):
            _fail(where, value, "a non-empty list of 3-vectors")
        return [_check(f"{where}[{i}]", row, VECTOR3) for i, row in enumerate(value)]
    if expected == VECTOR:
        if not (isinstance(value, list) and len(value) >= 1 and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)):
            _fail(where, value, "a non-empty list of finite numbers")
        return [float(v) for v in value]
    if expected == MATRIX:
        if not (isinstance(value, list) and len(value) >= 1):
            _fail(where, value, "a matrix (list of rows)")
        rows = [_check(f"{where}[{i}]", row, VECTOR) for i, row in enumerate(value)]
        if any(len(r) != len(rows) for r in rows):
            _fail(where, value, f"a square matrix ({len(rows)} rows of {len(rows)} numbers)")
        return rows
    if expected == VECTORS:
        if not (isinstance(value, list) and len(value) >= 1):
            _fail(where, value, "a non-empty list of vectors")
        rows = [_check(f"{where}[{i}]", row, VECTOR) for i, row in enumerate(value)]
        if any(len(r) != len(rows[0]) for r in rows):
            _fail(where, value, "vectors of one length")
        return rows
    if expected == TIMES:
        if not isinstance(value, list):
            _fail(where, value, "a list of positive times")
        out = [_check(f"{where}[{i}]", t, POSITIVE) for i, t in enumerate(value)]
        if any(b <= a for a, b in zip(out, out[1:])):
            _fail(where, value, "increasing times")
        return out
    raise AssertionError(expected)


def _where(source: str, options: dict, sec: str, key: str) -> str:
    """The place a value is blamed on: its command-line option, else the file's key."""
    return options.get((sec, key)) or f"{source}: [{sec}] {key}"


def _section(raw: dict, sec: str, source: str, options: dict) -> dict:
    given = raw.get(sec, {})
    if not isinstance(given, dict):
        _fail(f"{source}: [{sec}]", given, "a table")
    out = {}
    for key, val in given.items():
        if (sec, key) == ("system", "casimir") and isinstance(val, (int, float)) and not isinstance(val, bool):
            raise CaseError(f"{_where(source, options, sec, key)} = {val!r}: [system] casimir names the Casimir of the double bracket "
                            f"(one of {', '.join(SCHEMA[sec][key][0])}); the sphere's radius c = |Π| is [system] radius")
        if key not in SCHEMA[sec]:
            raise CaseError(f"{source}: unknown key [{sec}] {key!r}; valid keys: {', '.join(SCHEMA[sec])}")
        out[key] = _check(_where(source, options, sec, key), val, SCHEMA[sec][key][0])
    for key, (_, default, _) in SCHEMA[sec].items():
        out.setdefault(key, copy.deepcopy(default))
    return out


@dataclass(frozen=True)
class Case:
    """A parsed case: the system (a :class:`Model` or :class:`HeavyTop`) and the run settings."""

    name: str
    source: str
    system: Model | HeavyTop
    sections: dict
    raw: dict
    #: (section, key) -> value given on the command line; they win over [validation.quick/full]
    overrides: tuple = ()
    #: (section, key) -> the :class:`Option` it was given by (for messages)
    options: tuple = ()

    @property
    def kind(self):
        """The system's entry in :data:`fokker_planck.systems.registry.SYSTEMS`."""
        return system_kind(self.system)

    @property
    def magnet(self):
        """The :class:`~fokker_planck.magnets.Magnet` of a [system] kind = "magnet" case (SI units), else None;
        ``system`` is its dimensionless model (:meth:`Magnet.model`, c = σ = 1: θ = α, times in τ_N)."""
        if self.sections["system"]["kind"] != "magnet":
            return None
        return _build_magnet(self.raw, self.sections, self.source, dict(self.options))

    @property
    def ac_field(self) -> dict | None:
        """A magnet's AC field: {"amplitude" B₁ [T], "angular_frequency" ω [rad/s], "direction" e (3 numbers, or None for
        the default), "sine_direction" e′ (3 numbers, or None: linearly polarised)}, or None when the case has none
        (B(t) = [system] field + B₁(e cos ωt + e′ sin ωt); e′ ⟂ e: a field rotating from e towards e′)."""
        s = self.sections["system"]
        if s["kind"] != "magnet" or s["ac_amplitude"] is None:
            return None
        return {"amplitude": s["ac_amplitude"], "angular_frequency": s["ac_angular_frequency"], "direction": s["ac_direction"],
                "sine_direction": s["ac_sine_direction"]}

    @property
    def is_heavy_top(self) -> bool:
        return self.kind.name == "heavy-top"

    def __getitem__(self, sec: str) -> dict:
        return self.sections[sec]

    @property
    def mc_t_end(self) -> float:
        t = self.sections["monte-carlo"]["t_end"]
        return self.sections["time"]["t_end"] if t is None else t

    @property
    def burn_in(self) -> float:
        b = self.sections["monte-carlo"]["burn_in"]
        return 0.5 * self.mc_t_end if b is None else b

    def with_mode(self, mode: str) -> "Case":
        """The case with the [validation] quick/full overrides applied."""
        over = self.sections["validation"].get(mode, {})
        raw = copy.deepcopy(self.raw)
        for sec, table in over.items():
            if sec not in SCHEMA or sec == "validation" or not isinstance(table, dict):
                raise CaseError(f"{self.source}: [validation.{mode}] {sec!r} must be a table of one of {', '.join(s for s in SCHEMA if s != 'validation')}")
            raw.setdefault(sec, {}).update(table)
        return apply_overrides(parse_case(raw, source=self.source, name=self.name, options=dict(self.options)), dict(self.overrides), options=dict(self.options))

    def given(self, sec: str, key: str) -> bool:
        """Whether [sec] key was given (in the file, a mode table or on the command line)."""
        return _given(self.raw, sec, key)

    def origin(self, sec: str, key: str) -> str:
        """Where the value of [sec] key comes from, with the value: ``--lmax 2000``,
        ``case.toml: [solver] lmax = 2000`` or ``case.toml: [solver] lmax = 32 (default)``."""
        return _origin(self.source, dict(self.options), self.raw, self.sections, sec, key)

    def blame(self, exc: Exception, *keys: tuple[str, str]) -> CaseError:
        """``exc`` (raised by the model, problem or sampler built from ``keys``) as a
        CaseError that names where the offending value came from (the keys the message names)."""
        return _blame(exc, self.source, dict(self.options), self.raw, self.sections, keys)


def _given(raw: dict, sec: str, key: str) -> bool:
    table = raw.get(sec)
    return isinstance(table, dict) and key in table


def _origin(source: str, options: dict, raw: dict, sections: dict, sec: str, key: str) -> str:
    if (sec, key) in options:
        return options[(sec, key)]
    value = sections[sec][key]
    return f"{source}: [{sec}] {key} = {value!r}" + ("" if _given(raw, sec, key) else " (default)")


def _blame(exc: Exception, source: str, options: dict, raw: dict, sections: dict, keys) -> CaseError:
    named = [k for k in keys if re.search(rf"(?<![A-Za-z_]){re.escape(k[1])}(?![A-Za-z_])", str(exc))]
    chosen = named or [k for k in keys if (k in options or _given(raw, *k))] or list(keys)
    return CaseError("; ".join(_origin(source, options, raw, sections, *k) for k in chosen) + f": {exc}")


#: the keys that apply only to some systems: (section, key) -> the system kinds they apply to
APPLIES_TO = {
    ("system", "inertia"): ("rigid-body", "heavy-top"),
    ("system", "moments"): ("so4-rigid-body",),
    ("system", "matrix"): ("quadratic", "so4-rigid-body"),
    ("system", "field"): ("quadratic", "so4-rigid-body", "magnet"),
    ("system", "radius"): ("rigid-body", "quadratic"),
    ("system", "radii"): ("so4-rigid-body",),
    ("system", "chi"): ("heavy-top",),
    ("system", "mg"): ("heavy-top",),
    ("system", "casimir"): ("heavy-top", "so4-rigid-body"),
    ("noise", "eta"): ("heavy-top",),
    # a magnet: its noise and dissipation follow from the physics (fokker_planck.magnets), its own keys
    **{("system", k): ("magnet",) for k in ("anisotropy", "k1", "k2", "axis", "axes", "tensor", "volume", "saturation_magnetisation",
                                              "temperature", "damping", "gyromagnetic_ratio", "ac_amplitude", "ac_angular_frequency", "ac_direction",
                                              "ac_sine_direction")},
    **{k: ("rigid-body", "quadratic", "heavy-top", "so4-rigid-body") for k in (("noise", "sigma"), ("noise", "vectors"), ("dissipation", "theta"),
                                                                            ("dissipation", "form"))},
}


#: [validation] keys that apply only to some [validation] kinds
_VALIDATION_KEYS = {"probe": ("magnet-ac", "magnet-transient"), "start": ("magnet-transient",), "periods": ("magnet-ac",),
                    "records_per_period": ("magnet-ac",), "harmonics": ("magnet-ac",)}


def _q(text: str) -> str:
    return f'"{text}"'


def _check_applicable(raw: dict, sections: dict, source: str, options: dict) -> None:
    """Refuse a key that was given but does not apply to this case (decided by presence)."""
    kind = sections["system"]["kind"]
    for (sec, key), kinds in APPLIES_TO.items():
        if _given(raw, sec, key) and kind not in kinds:
            where = _where(source, options, sec, key)
            raise CaseError(f"{where}: applies only to [system] kind = {' or '.join(_q(k) for k in kinds)}, not to kind = {_q(kind)}; remove it")
    vkind = sections["validation"]["kind"]
    for key, kinds in _VALIDATION_KEYS.items():
        if _given(raw, "validation", key) and vkind not in kinds:
            raise CaseError(f"{_where(source, options, 'validation', key)}: applies only to [validation] kind = {' or '.join(_q(k) for k in kinds)}, "
                            f"not to kind = {_q(vkind)}; remove it")
    if vkind in ("magnet-ac", "magnet-transient") and kind != "magnet":
        raise CaseError(f"{_where(source, options, 'validation', 'kind')}: [validation] kind = {_q(vkind)} needs [system] kind = \"magnet\", not {_q(kind)}")
    init = sections["initial"]
    if init["kind"] == "von-mises-fisher" and kind in ("heavy-top", "so4-rigid-body"):
        raise CaseError(f"{_where(source, options, 'initial', 'kind')}: a von-mises-fisher start does not apply to kind = {_q(kind)} "
                        "(it starts uniform on its orbit); remove [initial]")
    for key in ("mean", "kappa"):
        if _given(raw, "initial", key) and init["kind"] != "von-mises-fisher":
            raise CaseError(f"{_where(source, options, 'initial', key)}: applies only to [initial] kind = \"von-mises-fisher\", not to kind = {_q(init['kind'])}")


_SYSTEM_KEYS = (("system", "inertia"), ("system", "moments"), ("system", "matrix"), ("system", "field"), ("system", "radius"), ("system", "radii"),
                ("system", "chi"), ("system", "mg"), ("system", "casimir"), ("noise", "sigma"), ("noise", "vectors"), ("noise", "eta"), ("dissipation", "theta"), ("dissipation", "form"))


_MAGNET_KEYS = tuple(("system", k) for k in ("anisotropy", "k1", "k2", "axis", "axes", "tensor", "volume", "saturation_magnetisation", "temperature",
                                              "damping", "field", "gyromagnetic_ratio"))
#: per anisotropy, the [system] keys it needs and those it refuses
_MAGNET_ANISOTROPY_KEYS = {"uniaxial": (("k1",), ("k2", "axes", "tensor")), "cubic": (("k1",), ("axis", "tensor")),
                           "tensor": (("tensor",), ("k1", "k2", "axis", "axes"))}


def _build_magnet(raw: dict, sections: dict, source: str, options: dict):
    """The Magnet of a [system] kind = "magnet" table (SI units; fokker_planck.magnets)."""
    from fokker_planck.magnets import ELECTRON_GYROMAGNETIC_RATIO, CubicAnisotropy, Magnet, TensorAnisotropy, UniaxialAnisotropy

    s = sections["system"]
    kind = s["anisotropy"]
    needs, refuses = _MAGNET_ANISOTROPY_KEYS[kind]
    missing = [k for k in needs + ("volume", "saturation_magnetisation", "temperature", "damping") if s[k] is None]
    if missing:
        raise CaseError(f"{source}: [system] kind = \"magnet\" needs {', '.join(missing)} (SI units; see fokker-planck --help)")
    for k in refuses:
        if _given(raw, "system", k):
            raise CaseError(f"{_where(source, options, 'system', k)}: does not apply to anisotropy = {_q(kind)}; remove it")
    ac_given = [k for k in ("ac_amplitude", "ac_angular_frequency", "ac_direction", "ac_sine_direction") if s[k] is not None]
    if ac_given and not (s["ac_amplitude"] is not None and s["ac_angular_frequency"] is not None):
        lacking = " and ".join(k for k in ("ac_amplitude", "ac_angular_frequency") if s[k] is None)
        raise CaseError(f"{_where(source, options, 'system', ac_given[0])}: an AC field needs ac_amplitude [T] and ac_angular_frequency [rad/s]; "
                        f"{lacking} missing")
    for key, what in (("ac_direction", "the AC field's direction e"), ("ac_sine_direction", "the direction e′ of the AC field's sin(ωt) component")):
        if s[key] is not None and not any(s[key]):
            _fail(_where(source, options, "system", key), s[key], f"a non-zero 3-vector ({what})")
    field = [0.0, 0.0, 0.0] if s["field"] is None else s["field"]
    if len(field) != 3:
        _fail(_where(source, options, "system", "field"), field, "the applied field B [T] of a magnet: a list of 3 finite numbers")
    try:
        if kind == "uniaxial":
            an = UniaxialAnisotropy(k1=s["k1"], axis=s["axis"])
        elif kind == "cubic":
            an = CubicAnisotropy(k1=s["k1"], k2=s["k2"], axes=np.eye(3) if s["axes"] is None else s["axes"])
        else:
            an = TensorAnisotropy(tensor=s["tensor"])
        return Magnet(anisotropy=an, volume=s["volume"], saturation_magnetisation=s["saturation_magnetisation"], temperature=s["temperature"],
                      damping=s["damping"], field=field, gyromagnetic_ratio=s["gyromagnetic_ratio"] or ELECTRON_GYROMAGNETIC_RATIO)
    except FokkerPlanckError as exc:
        if isinstance(exc, SolverError):
            raise
        raise _blame(exc, source, options, raw, sections, _MAGNET_KEYS) from None


def _build_system(raw: dict, sections: dict, source: str, options: dict) -> Model | HeavyTop:
    s, noise, diss = sections["system"], sections["noise"], sections["dissipation"]
    if s["kind"] == "magnet":
        return _build_magnet(raw, sections, source, options).model().model
    vectors = noise["vectors"]
    sigma = noise["sigma"]
    if vectors is not None and sigma is not None:
        raise CaseError(f"{source}: [noise] has both sigma and vectors; give one")
    try:
        if s["kind"] == "heavy-top":
            vec = np.array(vectors) if vectors is not None else (0.5 if sigma is None else sigma) * np.eye(3)
            eta = None if noise["eta"] is None else np.array(noise["eta"])
            if diss["form"] != "casimir":
                raise CaseError(f"{source}: [dissipation] form = {diss['form']!r}: the heavy top takes its Casimir from [system] casimir")
            if s["casimir"] in SO4_CASIMIRS:
                raise CaseError(f"{_where(source, options, 'system', 'casimir')} = {s['casimir']!r}: expected one of {', '.join(HEAVY_TOP_CASIMIRS)} for the heavy top")
            return HeavyTop(inertia=s["inertia"], chi=s["chi"], mg=s["mg"], sigma=vec, eta=eta, theta=diss["theta"], casimir=s["casimir"] or "Pi.Gamma")
        if s["kind"] == "so4-rigid-body":
            from fokker_planck.systems.so4 import SO4Hamiltonian, SO4Model, SO4Noise, so4_rigid_body

            if s["casimir"] in HEAVY_TOP_CASIMIRS:
                raise CaseError(f"{_where(source, options, 'system', 'casimir')} = {s['casimir']!r}: expected one of {', '.join(SO4_CASIMIRS)} for the SO(4) rigid body")
            if s["matrix"] is not None:
                if _given(raw, "system", "moments"):
                    raise CaseError(f"{source}: [system] has both moments and matrix; give one (moments: J = diag(λ); matrix: h = ½Π·AΠ + b·Π on R⁶)")
                h = SO4Hamiltonian(matrix=s["matrix"], field=np.zeros(6) if s["field"] is None else s["field"])
            else:
                if s["field"] is not None:
                    raise CaseError(f"{_where(source, options, 'system', 'field')}: applies only with [system] matrix (a quadratic h on R⁶)")
                h = so4_rigid_body(s["moments"])
            nz = SO4Noise(vectors=vectors) if vectors is not None else SO4Noise.isotropic(0.5 if sigma is None else sigma)
            return SO4Model(hamiltonian=h, noise=nz, dissipation=Dissipation(diss["theta"], diss["form"]), radii=s["radii"], casimir=s["casimir"] or "C2")
        if s["kind"] == "rigid-body":
            h = rigid_body(s["inertia"])
        else:
            if s["matrix"] is None:
                raise CaseError(f"{source}: [system] kind = \"quadratic\" needs matrix = [[..], [..], [..]]")
            h = QuadraticHamiltonian(matrix=s["matrix"], field=np.zeros(3) if s["field"] is None else s["field"])
        nz = Noise(vectors=vectors) if vectors is not None else Noise.isotropic(0.5 if sigma is None else sigma)
        return Model(hamiltonian=h, noise=nz, dissipation=Dissipation(diss["theta"], diss["form"]), radius=s["radius"])
    except CaseError:
        raise
    except FokkerPlanckError as exc:
        if isinstance(exc, SolverError):
            raise
        kind = s["kind"]
        keys = [k for k in _SYSTEM_KEYS if kind in APPLIES_TO.get(k, (kind,))]
        raise _blame(exc, source, options, raw, sections, keys) from None


def parse_case(raw: dict, *, source: str = "<case>", name: str | None = None, options: dict | None = None) -> Case:
    """A Case from a parsed TOML table; ``options`` maps (section, key) to the :class:`Option`
    that gave the value on the command line (for messages)."""
    options = dict(options or {})
    for sec in raw:
        if sec not in SCHEMA:
            raise CaseError(f"{source}: unknown section [{sec}]; valid sections: {', '.join(SCHEMA)}")
    sections = {sec: _section(raw, sec, source, options) for sec in SCHEMA}
    _check_applicable(raw, sections, source, options)
    system = _build_system(raw, sections, source, options)
    return Case(name=name or Path(source).stem, source=source, system=system, sections=sections, raw=raw, options=tuple(options.items()))


def load_case(path: str | Path) -> Case:
    """Read and check a case file (TOML): a :class:`Case` with every default filled in, or a CaseError naming the file, key and value at fault."""
    p = Path(path)
    try:
        text = p.read_bytes().decode("utf-8")
    except OSError as exc:
        raise CaseError(f"cannot read case file {str(p)!r}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise CaseError(f"{p}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start}); save the case file as UTF-8") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"{p}: not valid TOML: {exc}") from None
    return parse_case(raw, source=str(p))


def apply_overrides(case: Case, overrides: dict[tuple[str, str], Any], *, options: dict[tuple[str, str], str] | None = None) -> Case:
    """A new case with (section, key) values replaced, checked like file values.

    ``options`` maps (section, key) to the command-line text that gave it (``"--theta -1"``):
    a bad value is then blamed on that option, not on the case file."""
    if not overrides:
        return case
    labels = dict(case.options)
    labels.update({k: Option(v) for k, v in (options or {}).items()})
    raw = copy.deepcopy(case.raw)
    for (sec, key), val in overrides.items():
        if sec == "noise" and key == "sigma":
            raw.setdefault("noise", {}).pop("vectors", None)
        raw.setdefault(sec, {})[key] = val
    parsed = parse_case(raw, source=case.source, name=case.name, options=labels)
    merged = dict(case.overrides)
    merged.update(overrides)
    return Case(name=parsed.name, source=parsed.source, system=parsed.system, sections=parsed.sections, raw=parsed.raw, overrides=tuple(merged.items()),
                options=parsed.options)
