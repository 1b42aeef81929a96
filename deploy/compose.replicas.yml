# Two cloud replicas on one PostgreSQL behind one address, on top of docker-compose.yml
# (docs/scaling.md, "Replicas"):
#   docker compose -f docker-compose.yml -f compose.replicas.yml --env-file .env up -d
# An overlay rather than a profile: replicas change the one-box `cloud` service itself (its
# database and its port), which a profile cannot. The edge, robots and cameras keep using
# https://$HRC_HOST:$HRC_CLOUD_PORT, now haproxy (TCP, TLS passed through to the replicas,
# round robin over those whose /readyz answers). Each replica owns some cells through a
# per-cell PostgreSQL lease, hears the others' instructions (LISTEN/NOTIFY) and forwards
# predictions for their cells to them (HRC_CLOUD_ADVERTISE_URL). The database password is a
# file (deploy/make-secrets: postgres/password for the server, pgpass for the replicas),
# never an environment variable.

x-replica: &replica
  image: ${HRC_CLOUD_IMAGE:-hrc-cloud:latest}
  network_mode: host
  volumes:
    - ${HRC_SECRETS:-./secrets}/tokens.json:/run/secrets/tokens.json:ro
    - ${HRC_SECRETS:-./secrets}/cloud/tls.crt:/run/secrets/tls.crt:ro
    - ${HRC_SECRETS:-./secrets}/cloud/tls.key:/run/secrets/tls.key:ro
    - ${HRC_SECRETS:-./secrets}/ca.crt:/run/secrets/ca.crt:ro
    - ${HRC_SECRETS:-./secrets}/pgpass:/run/secrets/pgpass:ro
  depends_on:
    - postgres
  restart: unless-stopped

x-replica-env: &replica-env
  PYTHONUNBUFFERED: "1"
  HRC_DATABASE_URL: postgresql://hrc@127.0.0.1:${HRC_PG_PORT:-5432}/hrc
  PGPASSFILE: /run/secrets/pgpass  # libpq reads the password from here
  HRC_CLOUD_TOKENS_FILE: /run/secrets/tokens.json
  HRC_CLOUD_TLS_CERTFILE: /run/secrets/tls.crt
  HRC_CLOUD_TLS_KEYFILE: /run/secrets/tls.key
  HRC_CLOUD_REPLICA_CA_FILE: /run/secrets/ca.crt
  HRC_CLOUD_STALE_AFTER: ${HRC_STALE_AFTER:-2.0}

services:
  postgres:
    image: postgres:16.6-bookworm
    network_mode: host
    command: ["postgres", "-c", "listen_addresses=127.0.0.1", "-c", "port=${HRC_PG_PORT:-5432}"]
    environment:
      POSTGRES_USER: hrc
      POSTGRES_DB: hrc
      POSTGRES_PASSWORD_FILE: /run/secrets/postgres-password
    volumes:
      - pg-data:/var/lib/postgresql/data
      - ${HRC_SECRETS:-./secrets}/postgres/password:/run/secrets/postgres-password:ro
    healthcheck:
      test: ["CMD", "pg_isready", "-h", "127.0.0.1", "-p", "${HRC_PG_PORT:-5432}", "-U", "hrc"]
      interval: 5s
    restart: unless-stopped

  cloud:
    <<: *replica
    environment:
      <<: *replica-env
      HRC_CLOUD_PORT: ${HRC_CLOUD_REPLICA_1_PORT:-8444}
      HRC_CLOUD_ADVERTISE_URL: https://localhost:${HRC_CLOUD_REPLICA_1_PORT:-8444}

  cloud-2:
    <<: *replica
    environment:
      <<: *replica-env
      HRC_CLOUD_PORT: ${HRC_CLOUD_REPLICA_2_PORT:-8445}
      HRC_CLOUD_ADVERTISE_URL: https://localhost:${HRC_CLOUD_REPLICA_2_PORT:-8445}

  # The one address: haproxy in TCP mode, so TLS ends at the replicas (their certificate is
  # the one edges and robots already trust). Long-polls last up to 30 s: its timeouts are 60.
  cloud-lb:
    image: haproxy:3.0.5
    network_mode: host
    environment:  # (read by haproxy.cfg)
      LISTEN_PORT: ${HRC_CLOUD_PORT:-8443}
      REPLICA_1_PORT: ${HRC_CLOUD_REPLICA_1_PORT:-8444}
      REPLICA_2_PORT: ${HRC_CLOUD_REPLICA_2_PORT:-8445}
    volumes:
      - ./haproxy/replicas.cfg:/usr/local/etc/haproxy/haproxy.cfg:ro
      - ${HRC_SECRETS:-./secrets}/ca.crt:/usr/local/etc/haproxy/ca.crt:ro
    depends_on:
      - cloud
      - cloud-2
    restart: unless-stopped

  edge:
    depends_on:
      - zenoh
      - cloud-lb

volumes:
  pg-data:
