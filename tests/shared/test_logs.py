"""shared.logs.drop_native_noise in a real process: MediaPipe's native INFO and WARNING lines on descriptor 2 are
dropped, everything else passes in order, a traceback at exit included."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
NOISY = r"""
import os, sys
from shared.logs import drop_native_noise
drop_native_noise()
os.write(2, b"INFO: Created TensorFlow Lite XNNPACK delegate for CPU.\n")
os.write(2, b"WARNING: Read-only tensor #3 has an unaligned buffer\n")
print("kept 1", file=sys.stderr, flush=True)
os.write(2, b"W0000 00:00:1797559885.537672    6329 inference_runner_litert.cc:1433] Input tensor memory\n")
os.write(2, b"I0000 00:00:1797559885.687840    6330 gl_context.cc:81] GL version\n")
os.write(2, b"E0000 00:00:1797559885.687840    6330 calculator.cc:81] a native error\n")
os.write(2, b"ERROR: a TensorFlow Lite error\n")
print("kept 2", file=sys.stderr)
raise SystemExit(sys.argv[1] or 0)
"""


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", NOISY, *args], cwd=ROOT, capture_output=True, text=True, timeout=30, check=False
    )


def test_native_noise_is_dropped_and_the_rest_passes_in_order() -> None:
    done = run("")
    assert done.stderr.splitlines() == [
        "kept 1",
        "E0000 00:00:1797559885.687840    6330 calculator.cc:81] a native error",
        "ERROR: a TensorFlow Lite error",
        "kept 2",
    ]


def test_what_the_process_prints_as_it_dies_still_comes_out() -> None:
    done = run("it failed at the end")
    assert done.returncode == 1
    assert done.stderr.splitlines()[-1] == "it failed at the end"
