"""The package's layers: data flows one way, nothing lower imports higher, and inference never
imports the training code. Every ``import`` is read from the source (function-level ones too).

Command modules (``command.py``, ``*_command.py``) follow the same rule as the rest of their
package: a command imports only packages ranked below its own. Its one way across is a
dispatch relation listed in :data:`COMMAND_DISPATCH`: one command module, one higher module it
may import, and the reason. So a mesh operation that a command needs lives in a low package
(``mesh``, ``data``), never in ``eval``, and a new way across is a decision, written down here.
"""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "scanimate"

RANK = {
    "errors": -1,
    "config": 0, "utils": 0,
    "body": 1,
    "mesh": 2,
    "data": 3,
    "nets": 4, "render": 4,
    "models": 5, "synth": 5, "fit": 5,
    "train": 6,
    "animate": 7,
    "eval": 8, "export": 8, "refit": 8,
    "view": 9,
}
"""Lower ranks never import higher ones; packages of one rank do not import each other."""

TOP = {"cli.py", "demo.py", "__main__.py", "__init__.py"}
"""The command line itself, which dispatches to every stage."""

COMMAND_DISPATCH = {
    ("animate/command.py", "scanimate.export.gltf"):
        "`animate --format glb` and `--sequence` write their meshes with the exporter's GLB "
        "writer, the project's one glTF writer, rather than a second copy below animate",
}
"""(command module, the higher module it imports): why. The only imports across ranks."""


def _is_command(path: Path) -> bool:
    return path.name == "command.py" or path.name.endswith("_command.py")


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every scanimate import in a file."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = ([f"scanimate.{a.name}" for a in node.names] if node.module == "scanimate"
                     else [node.module])
            out += [(node.lineno, n) for n in names if n.startswith("scanimate.")]
        elif isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names if a.name.startswith("scanimate.")]
    return out


def _package_of(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def _modules() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if p.relative_to(PACKAGE).as_posix()
                  not in TOP)


def _dispatches(path: Path, module: str) -> bool:
    """Whether ``path`` is a command listed in :data:`COMMAND_DISPATCH` as importing
    ``module``."""
    return _is_command(path) and (path.relative_to(PACKAGE).as_posix(),
                                  module) in COMMAND_DISPATCH


def _violations(path: Path) -> list[str]:
    own = path.relative_to(PACKAGE).parts[0].removesuffix(".py")
    found = []
    for line, module in _imports(path):
        other = _package_of(module)
        if other is None or other not in RANK or other == own:
            continue
        where = f"{path.relative_to(PACKAGE)}:{line} imports {module}"
        if other == "train" and own != "train":
            found.append(where + " (only the trainer imports scanimate.train)")
        elif RANK[other] >= RANK[own] and not _dispatches(path, module):
            found.append(where + f" ({other} is not below {own})")
    return found


def test_every_package_has_a_rank():
    packages = {p.relative_to(PACKAGE).parts[0].removesuffix(".py") for p in _modules()}
    assert packages <= set(RANK), packages - set(RANK)


def test_import_direction():
    found = [v for p in _modules() for v in _violations(p)]
    assert not found, "\n".join(found)


def test_checker_catches_an_upward_import(tmp_path, monkeypatch):
    """The check itself can fail: a models module importing the trainer is caught."""
    fake = tmp_path / "scanimate"
    (fake / "models").mkdir(parents=True)
    bad = fake / "models" / "bad.py"
    bad.write_text("def f():\n    from scanimate.train.loop import seeded_generator\n"
                   "from scanimate.animate import avatar\n")
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", fake)
    found = _violations(bad)
    assert len(found) == 2
    assert any("bad.py:2" in f and "only the trainer" in f for f in found)
    assert any("bad.py:3" in f and "animate is not below models" in f for f in found)


def test_checker_catches_a_command_importing_across_ranks(tmp_path, monkeypatch):
    """A command is held to its package's rank: render's command reaching into eval for a mesh
    operation is caught; animate's listed import of the GLB writer passes, another export
    module does not."""
    fake = tmp_path / "scanimate"
    (fake / "render").mkdir(parents=True)
    (fake / "animate").mkdir()
    render = fake / "render" / "command.py"
    render.write_text("def f():\n    from scanimate.eval.metrics import closest_points\n"
                      "from scanimate.mesh.distance import closest_points\n")
    animate = fake / "animate" / "command.py"
    animate.write_text("from scanimate.export.gltf import write_glb\n"
                       "from scanimate.export.rig import rig\n")
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", fake)
    assert _violations(render) == [
        "render/command.py:2 imports scanimate.eval.metrics (eval is not below render)"]
    assert _violations(animate) == [
        "animate/command.py:2 imports scanimate.export.rig (export is not below animate)"]


def test_every_dispatch_relation_is_used():
    """A listed relation that no command makes any more is removed from the list."""
    made = {(p.relative_to(PACKAGE).as_posix(), m) for p in _modules() if _is_command(p)
            for _, m in _imports(p)}
    assert set(COMMAND_DISPATCH) <= made, set(COMMAND_DISPATCH) - made


@pytest.mark.parametrize("module", ["scanimate.config", "scanimate.body.skeleton",
                                    "scanimate.data.dataset", "scanimate.data.motion"])
def test_config_imports_no_torch_or_igl(module):
    """The settings, the skeleton's constants and the subject reader load without torch."""
    code = (f"import sys, {module}; bad = [m for m in sys.modules if m.split('.')[0] in "
            "('torch', 'igl', 'trimesh', 'skimage')]; print(bad); assert not bad")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
