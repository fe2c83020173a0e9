"""The import rules of docs/architecture.md, read from the source (AST), not from a running process.

Every ``import`` and ``from ... import`` in every module under robot_agent/, shared/ and console/
counts: at module level, inside functions, under ``if TYPE_CHECKING:``; relative imports are
resolved against the module's package. Strings are not imports: shared/cli.py names the upper
layers' subcommand modules as strings in its dispatch table and imports the chosen one by name
(``importlib``), which the AST cannot and does not follow; tests/test_agent_process.py checks
what a started agent process really loads.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("robot_agent", "shared", "console")


@dataclass(frozen=True)
class Rule:
    """Modules under one of ``importers`` (and under none of ``exempt``) import nothing under ``forbidden``.

    Each entry is a dotted prefix matched on whole components: ``robot_agent.drivers`` covers
    ``robot_agent.drivers.sim.node`` but not ``robot_agent.drivers_x``."""

    name: str
    importers: tuple[str, ...]
    forbidden: tuple[str, ...]
    exempt: tuple[str, ...] = ()


RULES = (
    Rule("shared imports neither robot_agent nor console", ("shared",), ("robot_agent", "console")),
    Rule("robot_agent never imports console", ("robot_agent",), ("console",)),
    Rule("only drivers/, mission/ and bench/ touch the simulator or pymunk", PACKAGES,
         ("robot_agent.drivers", "pymunk"),
         exempt=("robot_agent.drivers", "robot_agent.mission", "robot_agent.bench")),
    Rule("the pure layers (core, laws, estimation) import no zenoh and no rerun",
         ("robot_agent.core", "robot_agent.laws", "robot_agent.estimation"), ("zenoh", "rerun")),
)


@dataclass(frozen=True)
class Known:
    """A violation that is known, named and on its way out: the test passes while it exists and
    fails once it is gone, so that the entry is deleted with the import it excused."""

    importer: str  # the importing module, dotted
    imported: str  # the imported module (prefix), dotted
    why: str


# The integrator deletes these two when CommandQueue/Histogram/RateLimiter and the rerun
# recording helpers live in shared.realtime (issue 10).
KNOWN: tuple[Known, ...] = ()  # none: every rule holds

# What may sit directly in robot_agent/, beside the layer folders.
ROBOT_AGENT_ROOT = ["__init__.py"]


@dataclass(frozen=True)
class Violation:
    path: str  # relative to the scanned root
    line: int
    importer: str
    imported: str
    rule: str

    def __str__(self) -> str:
        return f"{self.path}:{self.line}: {self.importer} imports {self.imported} ({self.rule})"


def under(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def module_name(root: Path, path: Path) -> tuple[str, bool]:
    """(dotted name, is a package's __init__) of a .py file under ``root``."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    is_package = parts[-1] == "__init__"
    if is_package:
        parts.pop()
    return ".".join(parts), is_package


def imports_of(tree: ast.AST, module: str, is_package: bool) -> list[tuple[int, str]]:
    """(line, dotted module) for every import in ``tree``, wherever it stands. ``from a import b``
    gives ``a`` and ``a.b`` (``b`` may be a submodule); relative imports are made absolute."""
    package = module if is_package else module.rpartition(".")[0]
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".") if package else []
                base = base[: len(base) - (node.level - 1)] if node.level > 1 else base
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if node.module:
                found.append((node.lineno, target))
            found += [(node.lineno, f"{target}.{alias.name}") for alias in node.names if alias.name != "*"]
    return found


def check(root: Path, rules=RULES, packages=PACKAGES) -> list[Violation]:
    """Every rule broken by a module under ``root``/<package>, in file and line order."""
    out: list[Violation] = []
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            module, is_package = module_name(root, path)
            tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
            reported: list[tuple[int, str, str]] = []  # (line, imported, rule)
            for line, imported in imports_of(tree, module, is_package):
                for rule in rules:
                    if not any(under(module, p) for p in rule.importers) or any(under(module, p) for p in rule.exempt):
                        continue
                    if not any(under(imported, f) for f in rule.forbidden):
                        continue
                    # ``from a import b`` yields a, then a.b: one report per statement and rule
                    if any(ln == line and r == rule.name and under(imported, i) for ln, i, r in reported):
                        continue
                    reported.append((line, imported, rule.name))
                    out.append(Violation(str(path.relative_to(root)), line, module, imported, rule.name))
    return out


def is_known(v: Violation, known=KNOWN) -> Known | None:
    return next((k for k in known if v.importer == k.importer and under(v.imported, k.imported)), None)


# ---------------------------------------------------------------- the rules on this repository


def test_no_module_breaks_an_import_rule():
    broken = [v for v in check(REPO) if is_known(v) is None]
    assert not broken, "import rules broken (docs/architecture.md):\n" + "\n".join(map(str, broken))


def test_every_known_violation_still_exists_so_its_entry_is_deleted_with_it():
    found = check(REPO)
    gone = [k for k in KNOWN if not any(is_known(v, [k]) for v in found)]
    assert not gone, f"fixed, delete from KNOWN in tests/test_layers.py: {gone}"


def test_the_scan_sees_the_whole_tree():
    """A guard on the checker itself: every package is found and parsed, and it sees imports."""
    files = {p: sorted((REPO / p).rglob("*.py")) for p in PACKAGES}
    assert all(len(f) >= 10 for f in files.values()), {p: len(f) for p, f in files.items()}
    node = REPO / "robot_agent" / "node" / "agent_node.py"
    found = {name for _line, name in imports_of(ast.parse(node.read_text()), "robot_agent.node.agent_node", False)}
    assert {"zenoh", "robot_agent.core.agent_core", "robot_agent.node.rerun_log"} <= found  # the last in a function


def test_robot_agents_root_holds_only_the_package_marker():
    root = sorted(p.name for p in (REPO / "robot_agent").iterdir() if p.is_file() and p.suffix == ".py")
    assert root == ROBOT_AGENT_ROOT, "robot_agent/ holds layer folders; put a new module in its layer"


def test_the_dispatcher_names_upper_layers_only_as_strings():
    """shared/cli.py reaches robot_agent and console through module names in its table, imported
    when chosen; each name is a module that exists, and shared/ has no import of them (above)."""
    tree = ast.parse((REPO / "shared" / "cli.py").read_text())
    imported = {name for _line, name in imports_of(tree, "shared.cli", False)}
    assert not any(under(n, p) for n in imported for p in ("robot_agent", "console")), imported
    from shared.cli import SUBCOMMANDS

    upper = [mod for mod, _help in SUBCOMMANDS.values() if mod.split(".")[0] in ("robot_agent", "console")]
    assert len(upper) >= 8
    for mod in upper:
        assert (REPO / (mod.replace(".", "/") + ".py")).is_file(), mod


def test_only_the_dispatcher_imports_by_name_in_shared():
    """The lazy-by-name rule has one place: a dynamic import elsewhere in shared/ would be a
    dependency on an upper layer that the AST rules cannot see."""
    users = []
    for path in sorted((REPO / "shared").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call):
                f = node.func
                name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
                if name in ("import_module", "__import__"):
                    users.append(f"{path.relative_to(REPO)}:{node.lineno}")
    assert [u.split(":")[0] for u in users] == ["shared/cli.py"], users


# ---------------------------------------------------------------- the checker can fail


def write(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    for package in PACKAGES:
        (root / package).mkdir(exist_ok=True)
    return root


def test_the_checker_reports_each_rule_with_file_line_and_rule(tmp_path):
    root = write(tmp_path, {
        "shared/__init__.py": "",
        "shared/x.py": "import os\nfrom robot_agent.node import agent_node\n",
        "shared/y.py": "def later():\n    import console.app\n",
        "robot_agent/__init__.py": "",
        "robot_agent/core/__init__.py": "",
        "robot_agent/core/tick.py": "import zenoh\nfrom rerun import blueprint\nimport math\n",
        "robot_agent/laws/law.py": "from ..drivers.sim import world\n",
        "robot_agent/node/n.py": "from console.format import fmt\nimport pymunk\n",
        "robot_agent/mission/m.py": "import pymunk\nfrom robot_agent.drivers.sim import Simulator\n",
        "robot_agent/drivers/sim/s.py": "import pymunk\nimport zenoh\n",
        "console/c.py": "from robot_agent import drivers\n",
    })
    got = [(v.path, v.line, v.imported, v.rule) for v in check(root)]
    shared_rule, agent_rule, sim_rule, pure_rule = (r.name for r in RULES)
    assert got == [
        ("robot_agent/core/tick.py", 1, "zenoh", pure_rule),
        ("robot_agent/core/tick.py", 2, "rerun", pure_rule),
        ("robot_agent/laws/law.py", 1, "robot_agent.drivers.sim", sim_rule),  # relative, resolved
        ("robot_agent/node/n.py", 1, "console.format", agent_rule),
        ("robot_agent/node/n.py", 2, "pymunk", sim_rule),
        ("shared/x.py", 2, "robot_agent.node", shared_rule),
        ("shared/y.py", 2, "console.app", shared_rule),  # inside a function
        ("console/c.py", 1, "robot_agent.drivers", sim_rule),  # from a package import its subpackage
    ]
    assert str(check(root)[0]) == f"robot_agent/core/tick.py:1: robot_agent.core.tick imports zenoh ({pure_rule})"


def test_strings_naming_modules_are_not_imports(tmp_path):
    root = write(tmp_path, {
        "shared/cli.py": 'import importlib\nTABLE = {"agent": "robot_agent.node.cli", "console": "console.cli"}\n'
                         'def run(name):\n    return importlib.import_module(TABLE[name])\n',
    })
    assert check(root) == []


def test_relative_imports_resolve_from_the_package(tmp_path):
    tree = ast.parse("from . import a\nfrom .. import b\nfrom ..drivers.sim import c\nfrom .x import y\n")
    assert imports_of(tree, "robot_agent.node.m", False) == [
        (1, "robot_agent.node.a"), (2, "robot_agent.b"), (3, "robot_agent.drivers.sim"),
        (3, "robot_agent.drivers.sim.c"), (4, "robot_agent.node.x"), (4, "robot_agent.node.x.y")]
    # in a package's __init__, "." is the package itself
    assert imports_of(ast.parse("from . import a\n"), "robot_agent.node", True) == [(1, "robot_agent.node.a")]


def test_a_known_violation_is_excused_only_for_its_own_module_and_import(tmp_path):
    root = write(tmp_path, {
        "robot_agent/node/agent_node.py": "from robot_agent.drivers.sim.node_core import CommandQueue\n",
        "robot_agent/node/other.py": "from robot_agent.drivers.sim.node_core import CommandQueue\n",
    })
    found = check(root)
    excused = (Known("robot_agent.node.agent_node", "robot_agent.drivers.sim", "an example excuse"),)
    assert [v.path for v in found if is_known(v, excused) is None] == ["robot_agent/node/other.py"]


@pytest.mark.parametrize("name, prefix, expected", [
    ("robot_agent.drivers", "robot_agent.drivers", True),
    ("robot_agent.drivers.sim.node", "robot_agent.drivers", True),
    ("robot_agent.drivers_x", "robot_agent.drivers", False),
    ("rerun_target", "rerun", False),
    ("shared.rerun_target", "rerun", False),
])
def test_prefixes_match_whole_components(name, prefix, expected):
    assert under(name, prefix) is expected
