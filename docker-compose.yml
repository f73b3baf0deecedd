# maglev-lab on a department's lab server (docs/deploy.md).
#
#   docker compose up -d --build     first start: build the image, create the database in the
#                                    volume, print the demo accounts once (docker compose logs lab)
#   docker compose logs -f lab       the server's log
#   docker compose pull/build && docker compose up -d    upgrade: migrations run on start
#
# The database lives in the named volume `lab-data` (/data in the container): it survives
# `docker compose down`, rebuilds and upgrades; only `docker compose down -v` deletes it.
name: maglev-lab

services:
  lab:
    build: .
    image: maglev-lab:latest
    restart: unless-stopped
    ports:
      # host:container. With the TLS proxy below, publish on loopback only: "127.0.0.1:8080:8080"
      - "8080:8080"
    volumes:
      - lab-data:/data
    # Every option of `maglev-lab serve` is a MAGLEV_* variable (docs/deploy.md has the whole
    # list). The image already sets MAGLEV_ADDRESS=0.0.0.0, MAGLEV_PORT=8080,
    # MAGLEV_DATABASE=/data/lab.sqlite, MAGLEV_WEB_ROOT and MAGLEV_MIGRATIONS.
    environment:
      MAGLEV_THREADS: "2"
      MAGLEV_SCHEDULER_THREADS: "1"
      MAGLEV_MAX_SESSIONS_PER_USER: "4"
      MAGLEV_MAX_SESSION_S: "600"
      MAGLEV_IDLE_TIMEOUT_S: "300"
      MAGLEV_PASSWORD_COST: "interactive"
      # false: no demo accounts on the first start; create an admin with
      #   docker compose exec lab maglev-lab users create NAME admin
      MAGLEV_DEMO_ACCOUNTS: "true"
      # Behind a proxy that changes the Host header, list the public origin(s) here:
      # MAGLEV_ALLOWED_ORIGINS: "https://lab.example.edu"
      # With the TLS proxy below: believe its X-Forwarded-For and X-Forwarded-Proto (the client's
      # address for sign-in throttling, Secure cookies). Compose's networks are in 172.16.0.0/12;
      # list exactly the proxy's address where it is fixed (docs/security.md).
      # MAGLEV_TRUSTED_PROXIES: "172.16.0.0/12"
    # A real rig on a serial port: pass the device through, and give the server's user (lab) the
    # group that owns it on the host (`stat -c %g /dev/ttyACM0`, often dialout = 20).
    # devices:
    #   - /dev/ttyACM0:/dev/ttyACM0
    # group_add:
    #   - "20"
    # SIGTERM lets the server store its live sessions as stopped before it exits.
    stop_grace_period: 30s
    # Docker's log rotation, so that the log of a long-lived server stays bounded.
    logging:
      driver: local
      options:
        max-size: "10m"
        max-file: "5"

  # Optional: TLS in front with Caddy (automatic certificates from Let's Encrypt for a public
  # name; `tls internal` in deploy/Caddyfile for a lab network). Uncomment, set LAB_HOSTNAME,
  # publish the lab's port on loopback only (above), and uncomment caddy-data below.
  # proxy:
  #   image: caddy:2
  #   restart: unless-stopped
  #   depends_on:
  #     - lab
  #   ports:
  #     - "80:80"
  #     - "443:443"
  #   environment:
  #     LAB_HOSTNAME: lab.example.edu
  #   volumes:
  #     - ./deploy/Caddyfile:/etc/caddy/Caddyfile:ro
  #     - caddy-data:/data

  # Optional: a rig station (docs/rig-station.md), for the machine beside the rigs when the lab
  # server runs elsewhere (another compose project on the lab PC, or this one for a test). It
  # keeps one outbound link to the server; register it first:
  #   docker compose exec lab maglev-lab stations add room-101   (prints its token once)
  # and put the token in ./deploy/station.token, its rigs in ./deploy/station-rigs.json.
  # rig-station:
  #   image: maglev-lab:latest
  #   restart: unless-stopped
  #   command: ["rig-station", "--server", "ws://lab:8080", "--token-file", "/run/station.token",
  #             "--rigs", "/etc/maglev/rigs.json", "--spool", "/data/station-spool.sqlite"]
  #   healthcheck:
  #     disable: true             # the image's check asks the lab server's /healthz
  #   volumes:
  #     - ./deploy/station.token:/run/station.token:ro
  #     - ./deploy/station-rigs.json:/etc/maglev/rigs.json:ro
  #     - station-data:/data        # the spool survives restarts: nothing a run did is lost
  #   devices:
  #     - /dev/ttyACM0:/dev/ttyACM0
  #   group_add:
  #     - "20"                      # the group of the serial device on the host (dialout)

volumes:
  lab-data:
  # station-data:
  # caddy-data:
