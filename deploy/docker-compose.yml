# One cell: zenoh router, cloud decision service, edge box, sensor simulator.
#   cp deploy/example.env deploy/.env   # then fill it in
#   docker-compose -f deploy/docker-compose.yml --env-file deploy/.env up --build
version: "3.8"

services:
  zenoh:
    image: eclipse/zenoh:1.10.2  # the release of the eclipse-zenoh Python package we test with
    command: ["-c", "/etc/zenoh/router.json5"]
    volumes:
      - ./zenoh-router.json5:/etc/zenoh/router.json5:ro
    ports:
      - "7447:7447"
    restart: unless-stopped

  cloud:
    build:
      context: ..
      dockerfile: docker/cloud.Dockerfile
    environment:
      HRC_CLOUD_TOKENS_FILE: /run/secrets/hrc-tokens.json
      HRC_DATABASE_URL: sqlite:////var/lib/hrc/data/hrc-cloud.db
    volumes:
      - ${HRC_TOKENS_FILE:?set HRC_TOKENS_FILE}:/run/secrets/hrc-tokens.json:ro
      - cloud-data:/var/lib/hrc/data
    ports:
      - "8000:8000"
    restart: unless-stopped

  edge:
    build:
      context: ..
      dockerfile: docker/edge.Dockerfile
      args:
        MODEL_VARIANT: ${MODEL_VARIANT:-edge}
    environment:
      HRC_CLOUD_URL: http://cloud:8000
      HRC_CLOUD_TOKEN: ${HRC_EDGE_TOKEN:?set HRC_EDGE_TOKEN}
      HRC_ZENOH_CONNECT: tcp/zenoh:7447
      HRC_CELLS: ${HRC_CELL:-cell-1}
    volumes:
      - edge-spool:/var/lib/hrc/spool
    depends_on:
      - zenoh
      - cloud
    restart: unless-stopped

  sim:
    build:
      context: ..
      dockerfile: docker/edge.Dockerfile
      args:
        MODEL_VARIANT: ${MODEL_VARIANT:-edge}
    command: ["hrc", "sim", "synthetic", "--cell", "${HRC_CELL:-cell-1}", "--camera", "cam-1",
              "--cameras", "2", "--robot", "robot-1",
              "--zenoh-connect", "tcp/zenoh:7447", "--realtime"]
    depends_on:
      - zenoh
    restart: unless-stopped

volumes:
  cloud-data:
  edge-spool:
