"""Every file the project writes goes through `v2xsim.files.atomic_output` (temp file + rename),
so a killed run never leaves half a file that looks whole. A crash mid-write is hard to stage in
a test at each call site; instead this reads the source: a plain write anywhere but the few
places that write a scratch file, a buffer or a temporary they rename themselves fails here."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("sim", "v2xsim", "models", "benchmark")

#: (module, function, write) -> why that direct write is safe there; anything else in those
#: functions (e.g. an `open(path, "wb")` put in place of `atomic_output(path)`) still fails
ALLOWED = {
    ("v2xsim/files.py", "atomic_output", "open(..., 'w')"): "the temporary renamed over the target",
    ("sim/traffic.py", "write_inputs", ".write_text()"): "SUMO's inputs in a scratch folder",
    ("sim/town.py", "generate_network", ".write_text()"): "netgenerate's temporary, renamed after",
    ("benchmark/cache.py", "_atomic_savez", "np.savez_compressed()"): "into a memory buffer",
    ("benchmark/train.py", "_atomic_torch_save", ".save()"): "into atomic_output's file",
    ("benchmark/plots.py", "_save", ".savefig()"): "into atomic_output's file",
    ("v2xsim/rendering.py", "render_sample_bev", ".savefig()"): "into a memory buffer",
    ("v2xsim/maps.py", "_png", ".save()"): "into a memory buffer",
}

WRITE_METHODS = {"write_text", "write_bytes", "savefig", "save", "savetxt", "export", "tofile"}
SAVE_FUNCTIONS = {
    ("np", "savez"),
    ("np", "savez_compressed"),
    ("shutil", "copy"),
    ("shutil", "copy2"),
    ("shutil", "copyfile"),
}


def _is_write_mode(call: ast.Call) -> bool:
    modes = [*call.args[1:2], *(k.value for k in call.keywords if k.arg == "mode")]
    return any(
        isinstance(m, ast.Constant) and isinstance(m.value, str) and set(m.value) & set("wax")
        for m in modes
    )


def plain_writes(source: str) -> list[tuple[str, int, str]]:
    """(enclosing function, line, what) of every direct file write in `source`."""
    found: list[tuple[str, int, str]] = []

    def visit(node: ast.AST, function: str) -> None:
        for child in ast.iter_child_nodes(node):
            name = function
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = child.name
            if isinstance(child, ast.Call):
                func = child.func
                what = None
                if isinstance(func, ast.Name) and func.id == "open" and _is_write_mode(child):
                    what = "open(..., 'w')"
                elif isinstance(func, ast.Attribute) and func.attr in WRITE_METHODS:
                    what = f".{func.attr}()"
                elif (
                    isinstance(func, ast.Attribute)
                    and isinstance(func.value, ast.Name)
                    and (func.value.id, func.attr) in SAVE_FUNCTIONS
                ):
                    what = f"{func.value.id}.{func.attr}()"
                elif (
                    isinstance(func, ast.Attribute)
                    and func.attr == "open"
                    and _is_write_mode(child)
                ):
                    what = ".open(..., 'w')"
                if what:
                    found.append((function, child.lineno, what))
            visit(child, name)

    visit(ast.parse(source), "<module>")
    return found


def test_the_checker_finds_plain_writes():
    source = (
        "import numpy as np, torch\n"
        "def a(p):\n    p.write_text('x')\n"
        "def b(p):\n    with open(p, 'wb') as f:\n        f.write(b'')\n"
        "def c(p):\n    torch.save({}, p)\n"
        "def d(p):\n    np.savez(p, x=1)\n"
        "def e(p):\n    with p.open(mode='a') as f:\n        pass\n"
        "def ok(p):\n    return open(p).read(), open(p, 'rb').read()\n"
    )
    assert [(f, w) for f, _, w in plain_writes(source)] == [
        ("a", ".write_text()"),
        ("b", "open(..., 'w')"),
        ("c", ".save()"),
        ("d", "np.savez()"),
        ("e", ".open(..., 'w')"),
    ]


@pytest.mark.parametrize("package", PACKAGES)
def test_every_write_is_atomic(package):
    bad = []
    for path in sorted((ROOT / package).rglob("*.py")):
        module = path.relative_to(ROOT).as_posix()
        for function, line, what in plain_writes(path.read_text()):
            if (module, function, what) not in ALLOWED:
                bad.append(f"{module}:{line} {what} in {function}")
    assert bad == [], "write through v2xsim.files.atomic_output instead:\n" + "\n".join(bad)


def test_the_allowed_places_still_exist():
    """An allowance for a function that was renamed or removed would hide a new plain write."""
    for module, function, what in ALLOWED:
        writes = plain_writes((ROOT / module).read_text())
        assert (function, what) in {(f, w) for f, _, w in writes}, (module, function, what)
