"""The MediaPipe hand landmarker bundle, built offline from an official mediapipe wheel.

The current mediapipe wheel ships no model; mediapipe 0.10.21 ships the palm detector and hand landmark models.
A `hand_landmarker.task` is a zip of those two files under the names the Tasks API expects, so setup downloads
that wheel once through pip (a package registry, not a model hub) and repacks the two files.

    python -m services.extractor.hand_model [PATH]
"""

import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from shared.settings import get_settings

SOURCE_WHEEL = "mediapipe==0.10.21"
MEMBERS = {
    "mediapipe/modules/palm_detection/palm_detection_full.tflite": "hand_detector.tflite",
    "mediapipe/modules/hand_landmark/hand_landmark_full.tflite": "hand_landmarks_detector.tflite",
}


def build_bundle(target: Path) -> Path:
    """Write the bundle to `target` (atomically) unless it is already there; return its path."""
    if target.is_file():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(
            [
                sys.executable,
                "-m",
                "pip",
                "download",
                "--quiet",
                "--no-deps",
                "--only-binary=:all:",
                "--python-version",
                "3.11",
                "--platform",
                "manylinux_2_28_x86_64",
                "-d",
                tmp,
                SOURCE_WHEEL,
            ],
            check=True,
        )
        wheel = next(Path(tmp).glob("mediapipe-*.whl"))
        partial = target.with_suffix(".partial")
        with zipfile.ZipFile(wheel) as src, zipfile.ZipFile(partial, "w") as dst:
            for member, name in MEMBERS.items():
                dst.writestr(name, src.read(member))
        partial.replace(target)
    return target


if __name__ == "__main__":
    path = build_bundle(Path(sys.argv[1]) if len(sys.argv) > 1 else get_settings().hand_model)
    print(path)
