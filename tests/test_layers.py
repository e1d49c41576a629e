"""The layers of docs/architecture.md: what each package may import."""

import ast
import pkgutil
import subprocess
import sys
from pathlib import Path

import predictor

ROOT = Path(__file__).resolve().parents[1]
SIMULATORS = {"libsumo", "traci"}
FORBIDDEN_IN_PREDICTOR = SIMULATORS | {"gymnasium", "gym", "torch", "stable_baselines3"}


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", "") == "import_module":
            names |= {a.value.split(".")[0] for a in node.args if isinstance(a, ast.Constant)}
    return names


def test_predictor_imports_no_simulator_or_rl_package() -> None:
    for path in (ROOT / "predictor").rglob("*.py"):
        bad = _imports(path) & FORBIDDEN_IN_PREDICTOR
        assert not bad, f"{path.relative_to(ROOT)} imports {bad}"
        assert not _imports(path) & {"roundabout_env", "agents"}, path


def test_predictor_at_run_time_loads_none_of_them() -> None:
    mods = [m.name for m in pkgutil.walk_packages(predictor.__path__, "predictor.")]
    forbidden = sorted(FORBIDDEN_IN_PREDICTOR)
    code = (
        f"import sys; [__import__(m) for m in {mods!r}]; "
        f"print(sorted(set(sys.modules) & set({forbidden!r})))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_only_the_adapter_talks_to_sumo() -> None:
    users = sorted(
        str(p.relative_to(ROOT))
        for pkg in ("roundabout_env", "agents", "predictor")
        for p in (ROOT / pkg).rglob("*.py")
        if _imports(p) & SIMULATORS
    )
    assert users == ["roundabout_env/sumo_adapter.py"]


def test_roundabout_env_does_not_import_agents() -> None:
    for path in (ROOT / "roundabout_env").rglob("*.py"):
        assert "agents" not in _imports(path), path


def test_only_on_ray_imports_ray() -> None:
    users = sorted(
        str(p.relative_to(ROOT))
        for pkg in ("roundabout_env", "agents", "predictor")
        for p in (ROOT / pkg).rglob("*.py")
        if "ray" in _imports(p)
    )
    assert users == ["agents/on_ray.py"]
