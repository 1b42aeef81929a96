# A site: one zenoh router and N edge boxes, each edge serving its own cells; the cloud runs
# elsewhere (deploy/k8s/ or deploy/docker-compose.yml on a server) at $HRC_CLOUD_URL.
# On the router box:      docker compose -f deploy/site-compose.yml up -d zenoh
# On edge box k:          docker compose -f deploy/site-compose.yml up -d edge-k
# (all on one box for a try-out: `up -d`). Each edge has its own secrets directory from
# `HRC_EDGE_ID=edge-k HRC_CELL=cell-k HRC_HOST=$HRC_ROUTER_HOST deploy/make-secrets
# deploy/secrets/edge-k` (its zenoh login and cloud token; one CA for the site: docs/deploy.md)
# and its own health port. The router's ACL (deploy/zenoh/router.json5) lists each edge,
# camera and robot id with its keys: add theirs there when adding a box.
# Another edge is four lines: a service that merges &edge and names its id, cells, secrets
# and port.

x-edge: &edge
  image: ${HRC_EDGE_IMAGE:-hrc-edge:latest}
  network_mode: host
  # An edge whose router is not up yet (or whose token the cloud refuses) exits 1 with one
  # line; this policy retries it (docs/edge.md, "No router: exit, not wait").
  restart: unless-stopped
  command: ["hrc", "edge"]

x-edge-env: &edge-env
  PYTHONUNBUFFERED: "1"
  HRC_CLOUD_URL: ${HRC_CLOUD_URL:?set HRC_CLOUD_URL (https://cloud.example.com)}
  HRC_CLOUD_TOKEN_FILE: /run/secrets/edge.token
  SSL_CERT_FILE: /run/secrets/ca.crt
  HRC_ZENOH_MODE: client
  HRC_ZENOH_CONNECT: tls/${HRC_ROUTER_HOST:?set HRC_ROUTER_HOST}:7447
  HRC_ZENOH_CONFIG: /run/secrets/zenoh-edge.json5

services:
  zenoh:
    image: eclipse/zenoh:1.10.2
    network_mode: host
    restart: unless-stopped
    command: ["-c", "/etc/zenoh/router.json5"]
    volumes:
      - ./zenoh/router.json5:/etc/zenoh/router.json5:ro
      - ${HRC_ROUTER_SECRETS:-./secrets/router}/zenoh:/etc/zenoh/secrets:ro

  edge-1:
    <<: *edge
    environment: {<<: *edge-env, HRC_EDGE_ID: edge-1, HRC_CELLS: cell-1, HRC_HTTP_PORT: "9107"}
    volumes: ["edge-1-spool:/var/lib/hrc/spool", "./secrets/edge-1:/run/secrets:ro"]

  edge-2:
    <<: *edge
    environment: {<<: *edge-env, HRC_EDGE_ID: edge-2, HRC_CELLS: cell-2, HRC_HTTP_PORT: "9108"}
    volumes: ["edge-2-spool:/var/lib/hrc/spool", "./secrets/edge-2:/run/secrets:ro"]

volumes:
  edge-1-spool:
  edge-2-spool:
