"""The package and the command line's parser import no numerics (issue 13: import and --help
in a fraction of a second), and the option names repeat the registries exactly."""

from __future__ import annotations

import subprocess
import sys

import pytest

import fokker_planck as fp
from fokker_planck import schema as options

HEAVY = ("numpy", "scipy", "shtns", "numba", "matplotlib")


def _loaded_after(code: str) -> set[str]:
    probe = f"import sys\n{code}\nprint(' '.join(sorted(m for m in {HEAVY!r} if m in sys.modules)))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout.split()
    return set(out)


@pytest.mark.parametrize("code", [
    "import fokker_planck",
    "import fokker_planck.cli.main as c; c._parser().format_help()",
    "from fokker_planck.schema import SCHEMA, schema_text; schema_text()",
])
def test_no_numerics_are_imported(code):
    assert _loaded_after(code) == set()


def test_names_load_on_first_use():
    assert _loaded_after("import fokker_planck as fp; fp.Model") == {"numpy"}
    assert "numba" not in _loaded_after("import fokker_planck as fp; fp.FokkerPlanckProblem")
    with pytest.raises(AttributeError, match="no attribute 'nothing_here'"):
        fp.nothing_here  # noqa: B018


def test_every_public_name_resolves():
    for name in fp.__all__:
        assert getattr(fp, name) is not None


def test_option_names_repeat_the_registries():
    from fokker_planck.sampling.sde import SDE_SCHEMES
    from fokker_planck.spectral.timestepping import SCHEMES

    assert set(options.TIME_SCHEME_NAMES) == set(SCHEMES)
    assert set(options.SDE_SCHEME_NAMES) == set(SDE_SCHEMES)
    from fokker_planck.systems.registry import SYSTEMS
    from fokker_planck.validation import STRATEGIES

    assert set(options.VALIDATION_KINDS) == set(STRATEGIES)
    assert all(s.name == k and s.systems and set(s.systems) <= set(SYSTEMS) for k, s in STRATEGIES.items())
    from fokker_planck.spectral.sphere.evolution import observables

    p = fp.FokkerPlanckProblem(fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5)), lmax=4)
    assert tuple(observables(p.operator, p.initial("uniform"), t=0.0)) == options.OBSERVABLE_NAMES
