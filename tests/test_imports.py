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


# -- the layers ----------------------------------------------------------------------------
#: the package's layers, lowest first: a module may import its own layer and the ones below
LAYERS = (
    ("errors", "conventions", "schema", "checks", "resources", "executors", "threads"),
    ("geometry",),
    ("systems",),
    ("spectral", "sampling"),
    ("dynamics", "magnets"),
    ("io",),
    ("validation",),
    ("cli",),
)
RANK = {name: rank for rank, names in enumerate(LAYERS) for name in names}


def _package_imports() -> dict[str, set[str]]:
    """module -> the package's modules it imports (at the top or inside a function)."""
    import ast
    from pathlib import Path

    root = Path(fp.__file__).parent
    modules = {".".join(("fokker_planck", *f.relative_to(root).with_suffix("").parts)).removesuffix(".__init__"): f
               for f in root.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        out = graph.setdefault(name, set())
        tree = ast.parse(path.read_text())
        for block in ast.walk(tree):  # imports for annotations only (`if TYPE_CHECKING:`) never run
            if isinstance(block, ast.If) and ast.unparse(block.test) == "TYPE_CHECKING":
                block.body = []
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("fokker_planck"):
                found = {f"{node.module}.{a.name}" for a in node.names} & modules.keys()
                out |= found or ({node.module} & modules.keys())
            elif isinstance(node, ast.Import):
                out |= {a.name for a in node.names} & modules.keys()
    return graph


def _layer(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def test_every_module_belongs_to_a_layer():
    missing = {m for m in _package_imports() if _layer(m) not in RANK and _layer(m) not in (None, "__main__")}
    assert not missing, f"modules outside LAYERS: {sorted(missing)}"


def test_dependencies_point_down_the_layers():
    upward = sorted(f"{m} -> {t}" for m, targets in _package_imports().items() if _layer(m) in RANK
                    for t in targets if _layer(t) in RANK and RANK[_layer(t)] > RANK[_layer(m)])
    assert not upward, "imports that run back up:\n" + "\n".join(upward)


def test_no_import_circle():
    graph = _package_imports()
    graph = {m: {t for t in ts if t != "fokker_planck"} for m, ts in graph.items() if m != "fokker_planck"}
    state: dict[str, int] = {}

    def visit(m: str, path: list[str]) -> list[str] | None:
        state[m] = 1
        for t in sorted(graph.get(m, ())):
            if state.get(t) == 1:
                return path[path.index(t):] + [t] if t in path else [m, t]
            if t not in state and (cycle := visit(t, path + [t])):
                return cycle
        state[m] = 2
        return None

    cycles = [c for m in sorted(graph) if m not in state and (c := visit(m, [m]))]
    assert not cycles, "import circle: " + " -> ".join(cycles[0])


def test_every_registry_reference_resolves():
    """The registry names its pieces as "module:attribute" strings (resolved on first use): each must exist."""
    from dataclasses import fields

    from fokker_planck.systems.registry import SYSTEMS, resolve

    for kind in SYSTEMS.values():
        for f in fields(kind):
            value = getattr(kind, f.name)
            refs = value.values() if isinstance(value, dict) else [value] if isinstance(value, str) and ":" in value else []
            for ref in refs:
                assert callable(resolve(ref)) or resolve(ref) is not None, f"{kind.name}.{f.name}: {ref}"
