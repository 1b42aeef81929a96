# syntax=docker/dockerfile:1
# The cloud decision service. Build from the repository root:
#   docker build -f docker/cloud.Dockerfile -t hrc-cloud .
FROM python:3.11-slim AS build
WORKDIR /src
COPY pyproject.toml README.md ./
COPY shared shared
COPY cloud cloud
COPY edge edge
COPY hrc hrc
# Wheels for the project and its runtime dependencies (no torch: the base install has none).
RUN pip wheel --no-cache-dir --wheel-dir /wheels '.[postgres]'

FROM python:3.11-slim
RUN useradd --system --uid 10001 --home-dir /var/lib/hrc --create-home hrc
COPY --from=build /wheels /wheels
RUN pip install --no-cache-dir --no-index --find-links /wheels 'hrc[postgres]' && rm -rf /wheels
USER hrc
WORKDIR /var/lib/hrc
ENV HRC_DATABASE_URL=sqlite:////var/lib/hrc/hrc-cloud.db \
    HRC_CLOUD_TOKENS_FILE=/run/secrets/hrc-tokens.json \
    PYTHONUNBUFFERED=1
EXPOSE 8000
HEALTHCHECK --interval=10s --timeout=3s --retries=3 \
  CMD ["python", "-c", "import httpx, sys; sys.exit(httpx.get('http://127.0.0.1:8000/readyz').status_code != 200)"]
CMD ["hrc", "cloud", "--host", "0.0.0.0", "--port", "8000"]
