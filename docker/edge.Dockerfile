# syntax=docker/dockerfile:1
# The edge process (torch-free at run time) with its models built into the image.
#   docker build -f docker/edge.Dockerfile --build-arg MODEL_VARIANT=edge -t hrc-edge .
# The same image runs the sensor simulator: `hrc sim synthetic ...`.
FROM python:3.11-slim AS build
WORKDIR /src
COPY pyproject.toml README.md ./
COPY shared shared
COPY cloud cloud
COPY edge edge
COPY hrc hrc
RUN pip wheel --no-cache-dir --wheel-dir /wheels .

# Models: the only stage with torch. The CPU index keeps torch from pulling a CUDA build.
FROM python:3.11-slim AS models
ARG MODEL_VARIANT=edge
COPY --from=build /wheels /wheels
RUN pip install --no-cache-dir --index-url https://download.pytorch.org/whl/cpu torch==2.13.0 \
 && pip install --no-cache-dir --find-links /wheels 'hrc[train]'
RUN hrc export --model fusion --variant "$MODEL_VARIANT" --out /models \
 && hrc export --model safety --variant "$MODEL_VARIANT" --out /models \
 && hrc export --model contact --variant "$MODEL_VARIANT" --out /models

FROM python:3.11-slim
RUN useradd --system --uid 10001 --home-dir /var/lib/hrc --create-home hrc
COPY --from=build /wheels /wheels
RUN pip install --no-cache-dir --no-index --find-links /wheels hrc && rm -rf /wheels
COPY --from=models /models /models
USER hrc
WORKDIR /var/lib/hrc
ENV HRC_MODELS=/models \
    HRC_SPOOL=/var/lib/hrc/spool \
    HRC_HTTP_HOST=0.0.0.0 \
    HRC_HTTP_PORT=9107 \
    PYTHONUNBUFFERED=1
EXPOSE 9107
HEALTHCHECK --interval=10s --timeout=3s --retries=3 \
  CMD ["python", "-c", "import httpx, sys; sys.exit(httpx.get('http://127.0.0.1:9107/healthz').status_code != 200)"]
CMD ["hrc", "edge"]
