"""The shipped type stubs (ards/_host.pyi) describe exactly what the compiled module has."""

from __future__ import annotations

import ast
from pathlib import Path

import ards
from ards import _host

STUB = Path(ards.__file__).with_name("_host.pyi")


def stub_names() -> tuple[set[str], dict[str, set[str]]]:
    tree = ast.parse(STUB.read_text())
    top: set[str] = set()
    members: dict[str, set[str]] = {}
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            top.add(node.name)
        elif isinstance(node, ast.ClassDef):
            top.add(node.name)
            names = set()
            for item in node.body:
                if isinstance(item, ast.FunctionDef):
                    names.add(item.name)
                elif isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
                    names.add(item.target.id)
            members[node.name] = names
    return top, members


def test_stub_covers_every_public_name_and_member():
    top, members = stub_names()
    public = {n for n in dir(_host) if not n.startswith("__")}
    assert public == top
    for cls, names in members.items():
        real = {n for n in dir(getattr(_host, cls)) if not n.startswith("_")}
        real |= {"__init__"} if "__init__" in names else set()
        assert real == names, f"{cls}: stub {sorted(names ^ real)} differ"


def test_package_is_marked_typed_and_ships_the_stubs():
    """PEP 561: the py.typed marker sits next to _host.pyi in the installed package (the wheel
    takes every file of host_py/ards, see [tool.scikit-build] wheel.packages)."""
    from importlib import resources

    package = resources.files("ards")
    assert package.joinpath("py.typed").is_file()
    assert package.joinpath("_host.pyi").is_file()
    assert STUB.with_name("py.typed").is_file()
