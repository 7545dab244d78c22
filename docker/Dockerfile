# Images of the local stack, one stage per service. Build a stage with `--target NAME`:
#   gateway, planner (stub backend), extractor, executor: CPU only, no torch;
#   redis: Debian's redis-server, for machines that cannot pull the official redis image;
#   radosgw: a one-node Ceph cluster with the RADOS Gateway (S3), Debian's packages, for the compose `s3` profile;
#   planner-gpu: the real LVP backend, with PyPI's CUDA build of torch (several GB).
# Each service installs only its own requirements file, which pulls in requirements/shared.txt.
#
# Stage order matters: the classic builder (docker-compose 1.x, DOCKER_BUILDKIT=0) builds every stage that comes
# before the target, so planner-gpu stays last and nothing built for the CPU stack ever downloads torch.

ARG BASE_IMAGE=python:3.11-slim

FROM ${BASE_IMAGE} AS base
# PIP_CERT: pip trusts the image's system CA bundle instead of its own copy of certifi, so a base image that
# carries a site's CA bundle (scripts/compose_test.sh makes one) reaches the package index through its proxy.
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONPATH=/app \
    PYTHONUNBUFFERED=1 \
    PIP_CERT=/etc/ssl/certs/ca-certificates.crt \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_DEFAULT_TIMEOUT=180 \
    LVP_STORE=/var/lib/lvp/artifacts
WORKDIR /app
COPY requirements/ requirements/
# A venv gives `python` and `pip` the same meaning on python:3.11-slim and on a bare Debian base.
# The artifact folder exists in the image, owned by the service user, so a fresh named volume inherits that owner.
RUN python3 -m venv /opt/venv \
 && pip install -r requirements/shared.txt \
 && useradd --uid 10001 --create-home --shell /usr/sbin/nologin lvp \
 && mkdir -p /var/lib/lvp/artifacts \
 && chown lvp:lvp /var/lib/lvp/artifacts

FROM base AS gateway
COPY . .
USER lvp
EXPOSE 8000
CMD ["python", "-m", "services.gateway"]

FROM base AS planner
RUN pip install -r requirements/planner.txt
COPY . .
USER lvp
ENV LVP_PLANNER_BACKEND=stub
CMD ["python", "-m", "services.planner.worker"]

FROM base AS extractor
# mediapipe links EGL/GLES and pulls in the GUI build of OpenCV, whose cv2 needs X11/xcb, GL and GLib at import;
# Pinocchio (the Inspire hand for retargeting) links the OpenMP runtime.
RUN apt-get update \
 && apt-get install -y --no-install-recommends libgl1 libegl1 libgles2 libglib2.0-0 libx11-6 libxext6 libxcb1 \
    libsm6 libice6 libgomp1 \
 && rm -rf /var/lib/apt/lists/*
RUN pip install -r requirements/extractor.txt
COPY . .
# The MediaPipe bundle is built from a pinned wheel at build time: the running container needs no network.
RUN python -m services.extractor.hand_model /models/hand_landmarker.task
USER lvp
ENV LVP_HAND_MODEL=/models/hand_landmarker.task
CMD ["python", "-m", "services.extractor.worker"]

FROM base AS executor
# Pinocchio's wheels link the OpenMP runtime; the replay renders headless through EGL on Mesa (llvmpipe when there
# is no GPU): libegl1 (the loader), libegl-mesa0 (Mesa's EGL), libgl1-mesa-dri (the drivers), libgl1 (PyOpenGL).
# pyrender imports its pyglet viewer at import, and pyglet loads the X11 client libraries then (no display needed).
RUN apt-get update \
 && apt-get install -y --no-install-recommends libgomp1 libegl1 libegl-mesa0 libgl1-mesa-dri libgl1 \
    libx11-6 libxext6 libxrender1 libxi6 libxinerama1 libxrandr2 libxcursor1 libxxf86vm1 libxfixes3 \
 && rm -rf /var/lib/apt/lists/*
RUN pip install -r requirements/executor.txt
COPY . .
USER lvp
CMD ["python", "-m", "services.executor.worker"]

FROM ${BASE_IMAGE} AS redis
RUN apt-get update \
 && apt-get install -y --no-install-recommends redis-server \
 && rm -rf /var/lib/apt/lists/* \
 && mkdir -p /data
WORKDIR /data
CMD ["redis-server", "--appendonly", "yes", "--dir", "/data", "--protected-mode", "no"]

# The S3 server of the tests (scripts/s3_test_server.sh): monitor, manager and a memstore OSD on the container's
# loopback, radosgw on every address of the container. Objects live in the OSD's memory: a restart loses them.
FROM ${BASE_IMAGE} AS radosgw
RUN apt-get update \
 && apt-get install -y --no-install-recommends ceph-mon ceph-mgr ceph-osd radosgw ceph-common curl python3 \
 && rm -rf /var/lib/apt/lists/*
COPY scripts/s3_test_server.sh /usr/local/bin/s3_test_server.sh
ENV S3_TEST_DIR=/var/lib/lvp-s3 S3_TEST_HOST=127.0.0.1 S3_TEST_RGW_ADDR=0.0.0.0 S3_TEST_PORT=7480
EXPOSE 7480
CMD ["bash", "/usr/local/bin/s3_test_server.sh", "serve"]

FROM base AS planner-gpu
RUN pip install -r requirements/planner-lvp.txt
COPY . .
USER lvp
ENV LVP_PLANNER_BACKEND=lvp
CMD ["python", "-m", "services.planner.worker"]
