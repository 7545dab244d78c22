"""docker-compose.yml and docker/Dockerfile, checked without Docker: entry points, settings, volumes, image contents.

`make compose-test` (scripts/compose_test.sh) runs the stack for real; these tests catch the cheap mistakes first.
"""

import importlib.util
import re
import shlex
from pathlib import Path

import pytest
import yaml

from shared.settings import Settings

ROOT = Path(__file__).resolve().parents[1]
COMPOSE_FILE = ROOT / "docker-compose.yml"
DOCKERFILE = ROOT / "docker" / "Dockerfile"
GPU_STAGE = "planner-gpu"

COMPOSE = yaml.safe_load(COMPOSE_FILE.read_text())
SERVICES: dict[str, dict] = COMPOSE["services"]
S3_SERVICE = "s3"
BUILT = {name: spec for name, spec in SERVICES.items() if "build" in spec and name != S3_SERVICE}
"""The service images: every one but the s3 profile's radosgw, which runs no Python."""


def default(value: str) -> str:
    """What a compose value `${NAME:-default}` is when NAME is unset."""
    match = re.fullmatch(r"\$\{[A-Z0-9_]+:-(.*)\}", value)
    return match.group(1) if match else value


def dockerfile_stages() -> dict[str, dict]:
    """Each stage of the Dockerfile: its parent stage (None for an image) and the text of its RUN instructions."""
    text = re.sub(r"\\\n", " ", DOCKERFILE.read_text())  # join continued lines
    stages: dict[str, dict] = {}
    current = None
    for line in text.splitlines():
        words = line.split()
        if not words or words[0].startswith("#"):
            continue
        instruction = words[0].upper()
        if instruction == "FROM":
            image = words[1]
            current = words[3] if len(words) >= 4 and words[2].upper() == "AS" else f"<unnamed {len(stages)}>"
            stages[current] = {"parent": image if image in stages else None, "runs": []}
        elif instruction == "RUN" and current is not None:
            stages[current]["runs"].append(line.split(None, 1)[1])
    return stages


def requirement_names(path: Path) -> set[str]:
    """Distribution names a requirements file installs, following `-r` includes."""
    names: set[str] = set()
    for raw in path.read_text().splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        if line.startswith(("-r ", "--requirement ")):
            names |= requirement_names(path.parent / line.split(None, 1)[1])
        elif not line.startswith("-"):
            names.add(re.split(r"[\s\[<>=!~;@]", line, maxsplit=1)[0].lower().replace("_", "-"))
    return names


def pip_installs(command: str) -> set[str]:
    """Distribution names one RUN command installs with pip: from requirements files and named directly."""
    names: set[str] = set()
    for part in re.split(r"&&|;|\|\|", command):
        words = shlex.split(part)
        if "pip" not in words or "install" not in words:
            continue
        args = iter(words[words.index("install") + 1 :])
        for word in args:
            if word in ("-r", "--requirement"):
                names |= requirement_names(ROOT / next(args))  # WORKDIR /app holds the repo root
            elif not word.startswith("-") and word != ".":
                names.add(re.split(r"[\[<>=!~;@]", word, maxsplit=1)[0].lower())
    return names


def stage_packages(stage: str, stages: dict[str, dict]) -> set[str]:
    """Everything pip installs into a stage, its parent stages included."""
    names: set[str] = set()
    while stage is not None:
        for command in stages[stage]["runs"]:
            names |= pip_installs(command)
        stage = stages[stage]["parent"]
    return names


@pytest.mark.parametrize("service", sorted(BUILT))
def test_command_is_a_real_entry_point(service: str) -> None:
    command = SERVICES[service]["command"]
    assert command[:2] == ["python", "-m"], f"{service}: command must be `python -m MODULE`, got {command}"
    module = command[2]
    spec = importlib.util.find_spec(module)
    assert spec is not None and spec.origin, f"{service}: module {module} does not exist"
    if spec.submodule_search_locations is not None:  # a package runs its __main__.py
        assert importlib.util.find_spec(f"{module}.__main__") is not None, f"{service}: {module} has no __main__.py"
    else:
        source = Path(spec.origin).read_text()
        assert re.search(r"^if __name__ == [\"']__main__[\"']:", source, re.M), (
            f'{service}: {module} has no `if __name__ == "__main__":` block'
        )


def test_every_lvp_variable_is_a_setting() -> None:
    fields = set(Settings.model_fields)
    for path in (COMPOSE_FILE, DOCKERFILE):
        for name in sorted(set(re.findall(r"\bLVP_[A-Z0-9_]+\b", path.read_text()))):
            assert name.removeprefix("LVP_").lower() in fields, f"{path.name}: {name} is not a field of Settings"


def test_services_share_one_artifact_volume_at_the_store_path() -> None:
    for service, spec in BUILT.items():
        store = default(spec["environment"]["LVP_STORE"])
        mounts = {volume.split(":")[1]: volume.split(":")[0] for volume in spec["volumes"]}
        assert mounts.get(store) == "artifacts", f"{service}: the artifacts volume is not mounted at {store}"
    assert {default(spec["environment"]["LVP_STORE"]) for spec in BUILT.values()} == {"/var/lib/lvp/artifacts"}


def test_build_targets_are_stages_and_only_the_gpu_planner_installs_torch() -> None:
    stages = dockerfile_stages()
    targets = {service: spec["build"]["target"] for service, spec in BUILT.items()}
    assert set(targets.values()) <= set(stages), f"targets {targets} vs stages {sorted(stages)}"
    assert list(stages)[-1] == GPU_STAGE, "the GPU stage must come last (the classic builder builds all before it)"
    for service, target in targets.items():
        packages = stage_packages(target, stages)
        assert packages, f"{service}: stage {target} installs nothing"
        if target == GPU_STAGE:
            assert "torch" in packages
        else:
            assert "torch" not in packages, f"{service}: CPU stage {target} installs torch"
    gateway = stage_packages(targets["gateway"], stages)
    assert not gateway & {"torch", "mediapipe", "pin"}, "the gateway image must not carry torch, MediaPipe or Pinocchio"


def test_gpu_profile_runs_the_real_planner_on_an_nvidia_device() -> None:
    gpu = SERVICES["planner-gpu"]
    assert gpu["profiles"] == ["gpu"]
    assert gpu["environment"]["LVP_PLANNER_BACKEND"] == "lvp"
    assert any(volume.endswith(f":{gpu['environment']['LVP_MODEL_DIR']}:ro") for volume in gpu["volumes"])
    devices = gpu["deploy"]["resources"]["reservations"]["devices"]
    assert devices[0]["driver"] == "nvidia" and "gpu" in devices[0]["capabilities"]
    assert SERVICES["planner"]["environment"]["LVP_PLANNER_BACKEND"] == "stub"
    assert "profiles" not in SERVICES["planner"]


def test_redis_keeps_an_append_only_file_on_a_volume() -> None:
    redis = SERVICES["redis"]
    command = redis["command"]
    assert command[command.index("--appendonly") + 1] == "yes"
    assert any(volume.endswith(":/data") for volume in redis["volumes"])


def test_s3_profile_points_every_service_at_its_radosgw() -> None:
    s3 = SERVICES[S3_SERVICE]
    assert s3["profiles"] == ["s3"] and s3["build"]["target"] == "radosgw"
    assert "radosgw" in dockerfile_stages()
    env_file = dict(line.split("=", 1) for line in (ROOT / "docker" / "s3.env").read_text().splitlines() if "=" in line)
    assert env_file["COMPOSE_PROFILES"] == "s3"
    bucket = env_file["LVP_STORE"].removeprefix("s3://").split("/")[0]
    assert bucket == s3["environment"]["S3_TEST_BUCKET"]
    port = re.search(r"S3_TEST_PORT=(\d+)", DOCKERFILE.read_text())
    assert port is not None
    for service, spec in BUILT.items():
        env = spec["environment"]
        assert default(env["LVP_S3_ENDPOINT_URL"]) == f"http://{S3_SERVICE}:{port.group(1)}", service
        assert env["AWS_ACCESS_KEY_ID"] == s3["environment"]["S3_TEST_ACCESS_KEY"], service
        assert env["AWS_SECRET_ACCESS_KEY"] == s3["environment"]["S3_TEST_SECRET_KEY"], service


WORKER_QUEUES = {
    "planner": "planner",
    "planner-gpu": "planner",
    "extractor": "extractor",
    "executor": "executor",
    "webhooks": "webhooks",
}
"""Each worker service and the queue its worker takes jobs from."""


def _seconds(duration: str) -> float:
    """A compose duration (`90s`, `10m`, `1h30m`) in seconds."""
    parts = re.fullmatch(r"(?:(\d+)h)?(?:(\d+)m)?(?:(\d+)s)?", duration)
    assert parts is not None and duration, f"not a compose duration: {duration!r}"
    hours, minutes, seconds = (int(p or 0) for p in parts.groups())
    return hours * 3600 + minutes * 60 + seconds


@pytest.mark.parametrize("service", sorted(BUILT))
def test_every_service_has_a_health_check_that_starts_after_redis_is_healthy(service: str) -> None:
    spec = SERVICES[service]
    check = spec["healthcheck"]["test"]
    expected = ["gateway"] if service == "gateway" else ["worker", WORKER_QUEUES[service]]
    assert check == ["CMD", "python", "-m", "cli.healthcheck", *expected], check
    assert importlib.util.find_spec("cli.healthcheck") is not None
    assert spec["depends_on"]["redis"]["condition"] == "service_healthy"
    assert _seconds(spec["healthcheck"]["timeout"]) > 2 * 3.0  # cli.healthcheck's own network timeouts fit
    if service == "gateway":  # its /readyz needs a worker on every queue: it may not count failures before they run
        workers = [SERVICES[name] for name in ("planner", "extractor", "executor")]
        assert _seconds(spec["healthcheck"]["start_period"]) >= max(
            _seconds(w["healthcheck"]["start_period"]) for w in workers
        )


@pytest.mark.parametrize("service", sorted(WORKER_QUEUES))
def test_a_worker_may_finish_its_running_job_before_it_is_killed(service: str) -> None:
    field = "stage_timeout_s" if WORKER_QUEUES[service] == "planner" else "job_timeout_s"
    limit_s = Settings.model_fields[field].default
    assert _seconds(SERVICES[service]["stop_grace_period"]) >= limit_s


def test_tests_benches_caches_and_the_venv_stay_out_of_the_images() -> None:
    ignored = {line.strip() for line in (ROOT / ".dockerignore").read_text().splitlines()}
    assert {"tests", "bench", ".cache", ".venv", ".git"} <= ignored
