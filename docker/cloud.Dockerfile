# syntax=docker/dockerfile:1
# The cloud decision service: the cloud and shared packages only, no edge code and none of
# the edge's dependencies (onnxruntime, OpenCV, zenoh, numpy). From the repository root:
#   docker build -f docker/cloud.Dockerfile -t hrc-cloud .
# BASE is the official Python image by digest (re-pin: docs/deploy.md); CI builds on its own
# Debian bookworm base: --build-arg BASE=localhost/hrc-base:bookworm (.ci/base-image).
ARG BASE=python:3.11-slim-bookworm@sha256:b18992999dbe963a45a8a4da40ac2b1975be1a776d939d098c647482bcad5cba

FROM ${BASE} AS build
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_CERT=/etc/ssl/certs/ca-certificates.crt
COPY docker/install-locked /usr/local/bin/install-locked
COPY requirements.lock pyproject.toml README.md /src/
COPY shared /src/shared
COPY cloud /src/cloud
COPY hrc /src/hrc
# The load generators (hrc bench) stay out of the image: `hrc cloud` never imports them.
RUN rm -rf /src/hrc/benchmarks && install-locked /opt/hrc cloud,postgres

FROM ${BASE}
# The service user owns its state directory and the data volume's mount point, so a new
# named volume mounted there starts out owned by it (docker and podman copy the ownership).
RUN groupadd --system --gid 10001 hrc \
 && useradd --system --uid 10001 --gid hrc --home-dir /var/lib/hrc --shell /usr/sbin/nologin hrc \
 && install -d -o hrc -g hrc -m 0750 /var/lib/hrc /var/lib/hrc/data
COPY --from=build /opt/hrc /opt/hrc
COPY docker/healthcheck.py /opt/hrc/healthcheck.py
USER 10001:10001
WORKDIR /var/lib/hrc
ENV PATH=/opt/hrc/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    HRC_DATABASE_URL=sqlite:////var/lib/hrc/data/hrc-cloud.db \
    HRC_CLOUD_TOKENS_FILE=/run/secrets/hrc-tokens.json \
    HRC_CLOUD_HOST=0.0.0.0 \
    HRC_CLOUD_PORT=8080
EXPOSE 8080
HEALTHCHECK --interval=10s --timeout=5s --start-period=30s --retries=3 \
  CMD ["python", "/opt/hrc/healthcheck.py", "cloud"]
CMD ["hrc", "cloud"]
