"""The gateway stays light: it never imports torch, MediaPipe, Pinocchio or OpenCV."""

import subprocess
import sys


def test_gateway_imports_no_heavy_module() -> None:
    code = (
        "import sys, services.gateway.app as app; app.create_app(); "
        "print(','.join(m for m in ('torch', 'mediapipe', 'pinocchio', 'cv2', 'diffusers') if m in sys.modules))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        env={"LVP_REDIS_URL": "redis://unused", "PATH": ""},
    )
    assert result.stdout.strip() == ""
