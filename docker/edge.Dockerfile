# syntax=docker/dockerfile:1
# The edge process (torch-free: onnxruntime, zenoh, OpenCV) with the models of the
# repository's models/ directory baked in at /models (a directory mounted there replaces
# them). The same image runs the sensor sources (`hrc sim ...`) and, in CI, the zenoh router
# stand-in (docker/zenohd_standin.py). From the repository root:
#   docker build -f docker/edge.Dockerfile -t hrc-edge .
# BASE: as in cloud.Dockerfile.
ARG BASE=python:3.11-slim-bookworm@sha256:b18992999dbe963a45a8a4da40ac2b1975be1a776d939d098c647482bcad5cba

FROM ${BASE} AS build
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_CERT=/etc/ssl/certs/ca-certificates.crt
COPY docker/install-locked /usr/local/bin/install-locked
COPY requirements.lock pyproject.toml README.md /src/
COPY shared /src/shared
COPY edge /src/edge
COPY hrc /src/hrc
RUN install-locked /opt/hrc edge

FROM ${BASE}
# The spool volume's mount point belongs to the service user (see cloud.Dockerfile).
RUN groupadd --system --gid 10001 hrc \
 && useradd --system --uid 10001 --gid hrc --home-dir /var/lib/hrc --shell /usr/sbin/nologin hrc \
 && install -d -o hrc -g hrc -m 0750 /var/lib/hrc /var/lib/hrc/spool
COPY --from=build /opt/hrc /opt/hrc
COPY docker/healthcheck.py docker/zenohd_standin.py /opt/hrc/
# models/ may be missing (a fresh clone before trained defaults land): the glob then
# matches nothing and only the note is copied. No Dockerfile change when models/ fills up.
COPY docker/models.txt model[s] /models/
USER 10001:10001
WORKDIR /var/lib/hrc
# Incident files live on the spool's volume: kept across containers, writable under a
# read-only root file system (deploy/k8s/edge.yaml).
ENV PATH=/opt/hrc/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    HRC_MODELS=/models \
    HRC_SPOOL=/var/lib/hrc/spool \
    HRC_INCIDENTS_DIR=/var/lib/hrc/spool/incidents \
    HRC_HTTP_PORT=9107
EXPOSE 9107
HEALTHCHECK --interval=10s --timeout=5s --start-period=60s --retries=3 \
  CMD ["python", "/opt/hrc/healthcheck.py", "edge"]
CMD ["hrc", "edge"]
