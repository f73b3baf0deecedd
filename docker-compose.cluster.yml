# Several lab servers on one PostgreSQL database behind nginx (docs/scale-out.md):
#   MAGLEV_DB_PASSWORD=$(openssl rand -hex 16) docker compose -p maglev-lab-cluster -f docker-compose.cluster.yml up -d --build
# (-p: the project name; Debian 12's docker-compose 1.29 takes the same arguments and rejects a
# top-level `name:`.)
# The lab on http://localhost:8080 (nginx, deploy/nginx.conf). Each lab service runs its own live
# sessions; a request for a session another one holds is proxied there over the internal
# network. Back up with pg_dump (docs/scale-out.md); move an SQLite lab in with
# `maglev-lab migrate-store`.
x-lab: &lab
  build: .
  image: maglev-lab:latest
  restart: unless-stopped
  depends_on:
    postgres:
      condition: service_healthy
  environment: &lab-env
    MAGLEV_DATABASE: postgresql://lab:${MAGLEV_DB_PASSWORD:?set MAGLEV_DB_PASSWORD}@postgres:5432/lab
    MAGLEV_LEASE_S: "10"
    # nginx and the other lab service forward X-Forwarded-For: believed only from their fixed
    # addresses (10.89.0.8/29), not from the network's gateway 10.89.0.1, through which Docker's
    # port proxy hands on connections (from localhost, over IPv6) with the client's own header.
    MAGLEV_TRUSTED_PROXIES: "10.89.0.8/29"
    MAGLEV_THREADS: "2"
    MAGLEV_SCHEDULER_THREADS: "1"
    MAGLEV_MAX_SESSIONS_PER_USER: "4"
    MAGLEV_MAX_SESSION_S: "600"
    MAGLEV_IDLE_TIMEOUT_S: "300"
    MAGLEV_PASSWORD_COST: "interactive"
    MAGLEV_DEMO_ACCOUNTS: "true"
  stop_grace_period: 30s
  logging:
    driver: local
    options:
      max-size: "10m"
      max-file: "5"

services:
  postgres:
    image: postgres:15-bookworm
    restart: unless-stopped
    environment:
      POSTGRES_USER: lab
      POSTGRES_PASSWORD: ${MAGLEV_DB_PASSWORD:?set MAGLEV_DB_PASSWORD}
      POSTGRES_DB: lab
    volumes:
      - pg-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "lab", "-d", "lab"]
      interval: 5s
      timeout: 5s
      retries: 20
    networks: [lab]

  lab-1:
    <<: *lab
    environment:
      <<: *lab-env
      MAGLEV_SERVER_ID: lab-1
      MAGLEV_INTERNAL_URL: http://lab-1:8080
    networks:
      lab:
        ipv4_address: 10.89.0.11   # deploy/maglev-upstreams.conf

  lab-2:
    <<: *lab
    environment:
      <<: *lab-env
      MAGLEV_SERVER_ID: lab-2
      MAGLEV_INTERNAL_URL: http://lab-2:8080
    networks:
      lab:
        ipv4_address: 10.89.0.12   # deploy/maglev-upstreams.conf

  nginx:
    build:
      context: deploy
      dockerfile: Dockerfile.nginx
    restart: unless-stopped
    depends_on: [lab-1, lab-2]
    ports:
      - "8080:8080"
    networks:
      lab:
        ipv4_address: 10.89.0.10

networks:
  lab:
    ipam:
      config:
        - subnet: 10.89.0.0/24
          ip_range: 10.89.0.128/25   # postgres; the fixed addresses above stay free

volumes:
  pg-data:
