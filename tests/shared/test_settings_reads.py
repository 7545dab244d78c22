"""Settings are read at the entry points only: below them, every job and route gets them (and the store, records
and Redis built from them) passed in, through the worker context (shared.context) or the gateway's app state. And
every job of a plan runs through shared.jobs.run_job."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ENTRY_POINTS = {
    "shared/settings.py": "defines it",
    "shared/worker.py": "run_worker, a worker process's entry point",
    "services/gateway/__main__.py": "the gateway process",
    "services/gateway/app.py": "create_app, the gateway's app factory",
    "services/extractor/cli.py": "the extractor's CLI",
    "services/extractor/hand_model.py": "its __main__, which builds the bundle at LVP_HAND_MODEL",
    "services/planner/backends/lvp/convert.py": "the checkpoint conversion CLI",
}


def settings_reads(path: Path) -> list[int]:
    """Lines of `path` that import shared.settings.get_settings or call it through the module."""
    lines = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.module == "shared.settings":
            lines += [node.lineno for alias in node.names if alias.name == "get_settings"]
        elif isinstance(node, ast.Attribute) and node.attr == "get_settings":
            lines.append(node.lineno)
    return lines


def test_only_entry_points_read_the_settings() -> None:
    found = {}
    for path in sorted([*ROOT.glob("shared/**/*.py"), *ROOT.glob("services/**/*.py")]):
        name = str(path.relative_to(ROOT))
        if lines := settings_reads(path):
            found[name] = lines
    assert set(found) - set(ENTRY_POINTS) == set(), f"get_settings below the entry points: {found}"


def test_the_check_finds_a_read(tmp_path: Path) -> None:
    module = tmp_path / "m.py"
    module.write_text(
        "import shared.settings\nfrom shared.settings import Settings, get_settings\nshared.settings.get_settings()\n"
    )
    assert settings_reads(module) == [2, 3]


JOB_MODULES = [
    "services/planner/jobs.py",
    "services/extractor/jobs.py",
    "services/executor/jobs.py",
    "shared/selection.py",
]


def test_every_job_of_a_plan_goes_through_run_job() -> None:
    """Every RQ job function about a plan (public, taking the worker context and a `plan_id`) calls run_job."""
    jobs = {}
    for name in JOB_MODULES:
        for node in ast.parse((ROOT / name).read_text()).body:
            if isinstance(node, ast.FunctionDef) and not node.name.startswith("_"):
                params = [a.arg for a in node.args.args]
                if params[:2] == ["worker", "plan_id"]:
                    calls = {
                        c.func.id for c in ast.walk(node) if isinstance(c, ast.Call) and isinstance(c.func, ast.Name)
                    }
                    jobs[f"{name}:{node.name}"] = "run_job" in calls
    assert len(jobs) == 9 and all(jobs.values()), jobs
