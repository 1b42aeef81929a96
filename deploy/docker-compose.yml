# One cell on one box: zenoh router, cloud decision service, edge, NTU replay as the sensor.
# Walk-through: docs/deploy.md. In short, from the repository root:
#   deploy/make-secrets                       # CA, certificates, zenoh logins, tokens
#   cp deploy/example.env deploy/.env         # then adjust
#   docker compose -f deploy/docker-compose.yml --env-file deploy/.env up -d --build
# Every service uses the host's network (network_mode: host): a factory cell's cameras and
# robots reach the router and the cloud at this box's address, and no bridge network or
# port mapping stands between them. The secrets are files (deploy/secrets/, mounted read-only
# at /run/secrets); no token or password is put in an environment variable.
# CI runs this same file with deploy/compose.ci.yml on top (local images, zenoh stand-in).

x-hrc-env: &hrc-env
  PYTHONUNBUFFERED: "1"

services:
  zenoh:
    image: eclipse/zenoh:1.10.2  # the release of the eclipse-zenoh Python package in the lock
    network_mode: host
    command: ["-c", "/etc/zenoh/router.json5"]
    volumes:
      - ./zenoh/router.json5:/etc/zenoh/router.json5:ro
      - ${HRC_SECRETS:-./secrets}/zenoh:/etc/zenoh/secrets:ro
    restart: unless-stopped

  cloud:
    image: ${HRC_CLOUD_IMAGE:-hrc-cloud:latest}
    build:
      context: ..
      dockerfile: docker/cloud.Dockerfile
    network_mode: host
    environment:
      <<: *hrc-env
      HRC_CLOUD_PORT: ${HRC_CLOUD_PORT:-8443}
      HRC_CLOUD_TOKENS_FILE: /run/secrets/tokens.json
      HRC_CLOUD_TLS_CERTFILE: /run/secrets/tls.crt
      HRC_CLOUD_TLS_KEYFILE: /run/secrets/tls.key
      HRC_CLOUD_STALE_AFTER: ${HRC_STALE_AFTER:-2.0}
    volumes:
      - cloud-data:/var/lib/hrc/data
      - ${HRC_SECRETS:-./secrets}/tokens.json:/run/secrets/tokens.json:ro
      - ${HRC_SECRETS:-./secrets}/cloud/tls.crt:/run/secrets/tls.crt:ro
      - ${HRC_SECRETS:-./secrets}/cloud/tls.key:/run/secrets/tls.key:ro
    restart: unless-stopped

  edge:
    image: ${HRC_EDGE_IMAGE:-hrc-edge:latest}
    build:
      context: ..
      dockerfile: docker/edge.Dockerfile
    network_mode: host
    environment:
      <<: *hrc-env
      HRC_EDGE_ID: ${HRC_EDGE_ID:-edge-1}
      HRC_CELLS: ${HRC_CELL:-cell-1}
      HRC_CLOUD_URL: https://${HRC_HOST:-localhost}:${HRC_CLOUD_PORT:-8443}
      HRC_CLOUD_TOKEN_FILE: /run/secrets/edge.token
      SSL_CERT_FILE: /run/secrets/ca.crt  # httpx trusts the site CA for the cloud's HTTPS
      HRC_ZENOH_MODE: client
      HRC_ZENOH_CONNECT: tls/${HRC_HOST:-localhost}:7447
      HRC_ZENOH_CONFIG: /run/secrets/zenoh.json5
      HRC_HTTP_PORT: ${HRC_EDGE_HTTP_PORT:-9107}
    volumes:
      - edge-spool:/var/lib/hrc/spool
      - ${HRC_SECRETS:-./secrets}/edge.token:/run/secrets/edge.token:ro
      - ${HRC_SECRETS:-./secrets}/ca.crt:/run/secrets/ca.crt:ro
      - ${HRC_SECRETS:-./secrets}/zenoh-edge.json5:/run/secrets/zenoh.json5:ro
    # depends_on orders the starts, it does not wait for the router to listen: an edge that
    # finds no router (or a cloud refusing its token) exits 1 with one line in its log, and
    # the restart policy starts it again (docs/edge.md, "No router: exit, not wait").
    depends_on:
      - zenoh
      - cloud
    restart: unless-stopped

  # The sensor: the NTU RGB+D clip replayed in a loop at its own rate, as camera cam-1.
  # A real cell runs `hrc sim azure` (or its camera's own publisher) with the same login.
  replay:
    image: ${HRC_EDGE_IMAGE:-hrc-edge:latest}
    network_mode: host
    command: ["hrc", "sim", "ntu", "/data/ntu/S001C001P001R001A001.skeleton",
              "--cell", "${HRC_CELL:-cell-1}", "--camera", "${HRC_CAMERA:-cam-1}",
              "--loop", "--realtime"]
    environment:
      <<: *hrc-env
      HRC_ZENOH_MODE: client
      HRC_ZENOH_CONNECT: tls/${HRC_HOST:-localhost}:7447
      HRC_ZENOH_CONFIG: /run/secrets/zenoh.json5
    volumes:
      - ${HRC_NTU_DIR:-../../shared/data/ntu}:/data/ntu:ro
      - ${HRC_SECRETS:-./secrets}/ca.crt:/run/secrets/ca.crt:ro
      - ${HRC_SECRETS:-./secrets}/zenoh-camera.json5:/run/secrets/zenoh.json5:ro
    depends_on:
      - zenoh
    restart: unless-stopped

volumes:
  cloud-data:
  edge-spool:
