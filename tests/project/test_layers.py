"""The package's layering: a lower stage never imports an upper one, not even inside a function.

Every ``import``, ``from … import`` and ``importlib.import_module("…")`` with a literal name in
``app/`` is read with ``ast``, so a lazy import inside a function counts as much as one at the top.
"""

from __future__ import annotations

import ast
from pathlib import Path

APP = Path(__file__).resolve().parents[2] / "app"

# The layers from the bottom (the first name under ``app``): each may import the ones before it,
# never one after it.
LAYERS = (
    "core",  # data folder, atomic files, timers, signals, lazy exports
    "model",  # robot geometry, URDF, kinematics, mass, robot and servo libraries
    "planning",  # gait, body path, sway, default gait, online planner, presets
    "robot_import",  # its check derives the imported robot's default gait
    "servo",
    "physics",
    "tuning",  # runs the physics check; knows nothing of the servos
    "runtime",  # session, drive session
    "access",  # settings, tokens, Host, Origin and port rules: below both front ends
    "api",
    "ui",  # the designer serves the API beside it
    "cli",
    "__main__",  # the top: `python -m app`
)
# Beyond the order: the tuner never reaches for the servos.
_ALSO_FORBIDDEN = {"tuning": {"servo"}}
FORBIDDEN: dict[str, set[str]] = {
    layer: set(LAYERS[index + 1 :]) | _ALSO_FORBIDDEN.get(layer, set())
    for index, layer in enumerate(LAYERS)
}


def stage_of(module: str) -> str | None:
    """``app.servo.streamer`` -> ``servo``; None outside the package."""
    parts = module.split(".")
    if parts[0] != "app":
        return None
    return parts[1] if len(parts) > 1 else "app"


def module_name(path: Path, root: Path) -> str:
    relative = path.relative_to(root.parent).with_suffix("")
    parts = list(relative.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imported_modules(source: str, module: str, is_package: bool) -> set[str]:
    """Every module ``source`` imports, wherever the statement is, as absolute names."""
    found: set[str] = set()
    package = module if is_package else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join([*base, *([node.module] if node.module else [])])
            else:
                target = node.module or ""
            found.add(target)
            # ``from app import cli`` imports the module app.cli.
            found.update(f"{target}.{alias.name}" for alias in node.names)
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute | ast.Name)
            and (node.func.attr if isinstance(node.func, ast.Attribute) else node.func.id)
            == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            found.add(node.args[0].value)
    return found


def layer_violations(root: Path) -> list[str]:
    """``"app/planning/gait.py imports app.cli.common"`` for each import against ``FORBIDDEN``."""
    violations = []
    for path in sorted(root.rglob("*.py")):
        module = module_name(path, root)
        stage = stage_of(module)
        forbidden = FORBIDDEN.get(stage or "", set())
        imports = imported_modules(path.read_text(), module, path.name == "__init__.py")
        for target in sorted(imports):
            if stage_of(target) in forbidden:
                violations.append(f"{path.relative_to(root.parent)} imports {target}")
    return violations


def test_no_stage_imports_one_above_it():
    assert layer_violations(APP) == []


def test_every_stage_of_the_package_has_a_rule():
    stages = {stage_of(module_name(path, APP)) for path in APP.rglob("*.py")}
    assert stages - {"app"} <= set(FORBIDDEN), stages - set(FORBIDDEN)


def test_the_check_sees_lazy_relative_and_importlib_imports(tmp_path):
    root = tmp_path / "app"
    for package in ("servo", "cli", "planning", "model"):
        (root / package).mkdir(parents=True)
    for folder in (root, *root.iterdir()):
        (folder / "__init__.py").write_text("")
    (root / "planning" / "gait.py").write_text("def f():\n    from app.cli import common\n")
    (root / "servo" / "commands.py").write_text("from ..ui import designer\n")
    (root / "servo" / "late.py").write_text(
        "import importlib\nimportlib.import_module('app.api.app')\n"
    )
    (root / "model" / "kinematics.py").write_text("from app.runtime import session\n")
    (root / "cli" / "serve.py").write_text("from app.ui.designer import Designer\n")  # allowed
    assert layer_violations(root) == [
        "app/model/kinematics.py imports app.runtime",
        "app/model/kinematics.py imports app.runtime.session",
        "app/planning/gait.py imports app.cli",
        "app/planning/gait.py imports app.cli.common",
        "app/servo/commands.py imports app.ui",
        "app/servo/commands.py imports app.ui.designer",
        "app/servo/late.py imports app.api.app",
    ]
