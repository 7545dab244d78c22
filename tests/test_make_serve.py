"""`make serve` runs anonymous only when no API keys are set, or when LVP_ALLOW_ANONYMOUS asks for it: the real
Makefile, with a stand-in `lvp` that reports the environment it was started with."""

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def stamp(venv: Path) -> str:
    """The Makefile's stamp of an environment installed from the requirements as they are now."""
    done = subprocess.run(
        ["make", "-s", "-C", str(ROOT), "--eval", "print-stamp: ; @echo $(STAMP)", "print-stamp", f"VENV={venv}"],
        capture_output=True,
        text=True,
        check=True,
    )
    return done.stdout.strip()


def served_with(tmp_path: Path, **env: str) -> str:
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    lvp = venv / "bin" / "lvp"
    lvp.write_text('#!/bin/sh\necho "anonymous=$LVP_ALLOW_ANONYMOUS args=$*"\n')
    lvp.chmod(0o755)
    Path(stamp(venv)).touch()  # installed from the current requirements: make skips the setup
    clean = {k: v for k, v in os.environ.items() if k not in ("LVP_API_KEYS", "LVP_ALLOW_ANONYMOUS")}
    done = subprocess.run(
        ["make", "-s", "-C", str(ROOT), "serve", f"VENV={venv}"],
        env={**clean, **env},
        capture_output=True,
        text=True,
        timeout=30,
        check=True,
    )
    return done.stdout.strip()


@pytest.mark.parametrize(
    "env,anonymous",
    [
        ({}, "true"),
        ({"LVP_API_KEYS": "k1,k2"}, "false"),
        ({"LVP_API_KEYS": "k1", "LVP_ALLOW_ANONYMOUS": "true"}, "true"),
        ({"LVP_ALLOW_ANONYMOUS": "false"}, "false"),
    ],
)
def test_make_serve_is_anonymous_only_without_keys(tmp_path: Path, env: dict[str, str], anonymous: str) -> None:
    assert served_with(tmp_path, **env) == f"anonymous={anonymous} args=serve"


def dry_run(venv: Path, target: str) -> str:
    done = subprocess.run(
        ["make", "-n", "-C", str(ROOT), target, f"VENV={venv}"], capture_output=True, text=True, timeout=30, check=True
    )
    return done.stdout


@pytest.mark.parametrize("target", ["serve", "demo"])
def test_make_does_not_reinstall_when_the_requirements_did_not_change(tmp_path: Path, target: str) -> None:
    installed = Path(stamp(tmp_path))
    installed.touch()
    os.utime(installed, (0, 0))  # older than every file it was installed from, as after a fresh checkout
    assert "pip install" not in dry_run(tmp_path, target)
    installed.rename(tmp_path / ".installed-0000000000000000")  # installed from other requirements
    assert "pip install" in dry_run(tmp_path, target)
