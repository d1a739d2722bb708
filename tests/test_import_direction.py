"""The package's layers: data flows one way, nothing lower imports higher, and inference never
imports the training code. Every ``import`` is read from the source (function-level ones too)."""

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
        elif not _is_command(path) and RANK[other] >= RANK[own]:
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


@pytest.mark.parametrize("module", ["scanimate.train.config", "scanimate.config"])
def test_config_imports_no_torch_or_igl(module):
    code = (f"import sys, {module}; bad = [m for m in sys.modules if m.split('.')[0] in "
            "('torch', 'igl', 'trimesh', 'skimage')]; print(bad); assert not bad")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
