"""The package layering (README, Layout): `sim`, `perception` (model code) and `control` do not import each other;
`perception.generate` (the dataset generator), `perception.overview` (a labelled picture of a rendered scene) and
`perception.family_scores` (which rebuilds a test image's scene to name its families) may use `sim`; `pour` sits above all; `scenes` (data and label
tables), `commandline` (exit codes, output-file checks) and `strict_config` (the configuration reader) are below
all. Checked on the source, every import statement (those inside functions included), and on a
fresh interpreter for what `control` and `perception.geometry` load.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FIRST_PARTY = {"commandline", "strict_config", "scenes", "sim", "perception", "control", "pour", "benchmarks", "run_demo"}
# layer (package, or one module of it) -> the first-party packages it may import besides itself
MAY_IMPORT = {
    "commandline": set(),
    "strict_config": set(),
    "scenes": set(),
    "sim": {"commandline", "strict_config", "scenes"},
    "control": {"commandline", "strict_config"},
    "perception": {"commandline", "strict_config", "scenes"},
    "perception.generate": {"commandline", "strict_config", "scenes", "sim"},
    "perception.overview": {"commandline", "strict_config", "scenes", "sim"},
    "perception.family_scores": {"commandline", "strict_config", "scenes", "sim"},
    "pour": {"commandline", "strict_config", "scenes", "sim", "perception", "control"},
}


def _layer(module: str) -> str:
    """The layer of a dotted module name: its package, or the module itself when it has a rule of its own."""
    return module if module in MAY_IMPORT else module.split(".")[0]


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in a file; relative imports stay inside their package."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.lineno, node.module))
            out += [(node.lineno, f"{node.module}.{alias.name}") for alias in node.names]
    return out


def _violations(module: str, imported: str) -> list[str]:
    own, target = _layer(module), _layer(imported)
    top = imported.split(".")[0]
    if top not in FIRST_PARTY or target == own or (top == own.split(".")[0] and "." not in target):
        return []  # outside the project, or inside its own package (a module with a rule of its own aside)
    if top in MAY_IMPORT[own] or target in MAY_IMPORT[own]:
        return []
    return [f"{module} imports {imported}"]


def test_every_package_imports_only_the_layers_below_it():
    checked, bad = 0, []
    for package in ("commandline", "strict_config", "scenes", "sim", "perception", "control", "pour"):
        for path in sorted((REPO / package).rglob("*.py")):
            module = ".".join(path.relative_to(REPO).with_suffix("").parts).removesuffix(".__init__")
            for line, imported in _imports(path):
                bad += [f"{v} (line {line})" for v in _violations(module, imported)]
            checked += 1
    assert checked > 40 and not bad, bad


def test_the_rules_catch_a_wrong_import():
    assert _violations("control.skills", "sim.env") and _violations("sim.env", "perception.geometry")
    assert _violations("perception.geometry", "control") and _violations("perception.train", "sim")
    assert _violations("perception.dataset", "perception.generate")  # the model code would reach sim through it
    assert _violations("sim.kitchen", "pour") and _violations("scenes.iit_aff", "sim")
    assert not _violations("perception.generate", "sim") and not _violations("pour.episode", "control.ik")
    assert not _violations("perception.train", "perception.dataset") and not _violations("sim.env", "scenes")
    assert _violations("commandline.files", "pour") and _violations("commandline.exit_codes", "scenes")
    assert not _violations("control.skills", "commandline") and not _violations("perception.predict", "commandline")


def test_control_and_geometry_load_neither_sim_nor_pour_nor_torch():
    code = ("import sys, control, perception.geometry; "
            "bad = [m for m in ('sim', 'pour', 'torch') if m in sys.modules]; "
            "assert not bad, bad; "
            "assert not any(m.startswith('perception.') and not m.startswith('perception.geometry')"
            "               for m in sys.modules)")
    subprocess.run([sys.executable, "-c", code], check=True)
