"""The import rules of ../shared/DESIGN.md section 1 and issue 21, checked on the source.

Imports run one way: adapters and runtime use model; runtime's server wires adapters in;
model imports neither. So, for every .py file under the three package folders, every
`import` / `from ... import` (top level or inside a function, relative ones resolved):

- adapters/ imports nothing from runtime/ (a source or sink speaks model.motion.frames.PoseFrames);
- runtime/ imports nothing from model/eval (the live path reads BVH through model.motion.reader);
- model/ imports nothing from runtime/ or adapters/.

Two exceptions, named here. runtime/stream_eval.py is the `umsd eval-stream` command, which
scores the runtime's own output with model/eval's classifiers and metrics; runtime/transfer_cli.py
is `umsd transfer`, which runs a student through the runtime's stylizer or a teacher through
model/eval/transfer.py. Both are commands beside the runtime, not on the live path: the test
also checks that no other runtime or adapters module imports them.
"""
from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("adapters", "runtime", "model")
# folder -> the module prefixes its files must not import
FORBIDDEN = {
    "adapters": ("umsd_live.runtime",),
    "runtime": ("umsd_live.model.eval",),
    "model": ("umsd_live.runtime", "umsd_live.adapters"),
}
ALLOWED = {("runtime/stream_eval.py", "umsd_live.model.eval"),  # the module docstring says why
           ("runtime/transfer_cli.py", "umsd_live.model.eval")}


def _module_of(path: Path) -> str:
    """adapters/vmc_io.py -> umsd_live.adapters.vmc_io; model/motion/__init__.py -> umsd_live.model.motion."""
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(["umsd_live", *parts])


def imports_of(path: Path) -> list[tuple[int, list[str]]]:
    """Every import statement of `path` -> [(line, [absolute names it may load])]: `import a.b` gives
    a.b, `from p import x` gives p and p.x (x may be a submodule), relative names resolved."""
    tree = ast.parse(path.read_text(), str(path))
    package = _module_of(path) if path.name == "__init__.py" else _module_of(path).rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, [a.name]) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: climb level - 1 packages above this file's own
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.append((node.lineno, [mod] + [f"{mod}.{a.name}" for a in node.names]))
    return out


def _files(folder: str) -> list[Path]:
    return sorted(p for p in (REPO / folder).rglob("*.py") if "__pycache__" not in p.parts)


def violations(folder: str) -> list[str]:
    bad = []
    for p in _files(folder):
        rel = p.relative_to(REPO).as_posix()
        for line, names in imports_of(p):
            hits = [m for m in names for prefix in FORBIDDEN[folder]
                    if (m == prefix or m.startswith(prefix + ".")) and (rel, prefix) not in ALLOWED]
            if hits:
                bad.append(f"{rel}:{line} imports {hits[0]}")
    return bad


@pytest.mark.parametrize("folder", PACKAGES)
def test_no_import_runs_against_the_layers(folder):
    assert _files(folder), f"no .py files under {folder}/"
    assert violations(folder) == []


def test_the_eval_stream_exception_is_used_by_nothing_else():
    for folder in ("adapters", "runtime"):
        for p in _files(folder):
            mods = {m for _, names in imports_of(p) for m in names}
            assert "umsd_live.runtime.stream_eval" not in mods and "umsd_live.runtime.transfer_cli" not in mods, p


def test_the_checker_sees_relative_nested_and_from_package_imports(tmp_path, monkeypatch):
    # a throwaway tree shaped like the repo: each kind of import the rules must catch
    monkeypatch.setattr(sys.modules[__name__], "REPO", tmp_path)
    (tmp_path / "adapters").mkdir()
    (tmp_path / "adapters" / "x.py").write_text("def f():\n    from ..runtime.stream import Stylizer\n")
    (tmp_path / "adapters" / "y.py").write_text("from umsd_live import runtime\nimport numpy\n")
    (tmp_path / "runtime").mkdir()
    (tmp_path / "runtime" / "z.py").write_text("from umsd_live.model.eval.transfer import load_model\n")
    (tmp_path / "model" / "motion").mkdir(parents=True)
    (tmp_path / "model" / "motion" / "w.py").write_text("from ...adapters import base\nfrom .skeleton import JOINTS\n")
    assert violations("adapters") == ["adapters/x.py:2 imports umsd_live.runtime.stream",
                                      "adapters/y.py:1 imports umsd_live.runtime"]
    assert violations("runtime") == ["runtime/z.py:1 imports umsd_live.model.eval.transfer"]
    assert violations("model") == ["model/motion/w.py:1 imports umsd_live.adapters"]
