"""`lvp` run as a user runs it: a real process, its exit status and output; no output of it may hold a traceback."""

import subprocess
import sys

from tests.conftest import API_KEY

LVP = [sys.executable, "-m", "cli.main"]


def lvp(*args: str, url: str | None = None, key: str = API_KEY, timeout_s: float = 180) -> subprocess.CompletedProcess:
    """`lvp ARGS` (with `--url URL --key KEY` when `url` is given)."""
    remote = ["--url", url, "--key", key] if url is not None else []
    result = subprocess.run([*LVP, *args, *remote], capture_output=True, text=True, timeout=timeout_s)
    assert "Traceback" not in result.stdout + result.stderr, result.stderr
    return result


def one_line_error(result: subprocess.CompletedProcess, status: int, *words: str) -> str:
    """Assert that the command failed with `status` and one line on stderr holding every word; that line."""
    assert result.returncode == status, (result.returncode, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    for word in words:
        assert word in lines[0], (word, lines[0])
    return lines[0]
