# PaaS on one host: a Zenoh router and a scalable planner, both from the repo's image.
#   docker compose up --build -d
#   docker compose up -d --scale planner=3        # more replicas share the queries
#   paas plan request.json --connect tcp/127.0.0.1:7447
# The router is a plain Zenoh router: it can be swapped for the eclipse/zenoh (zenohd)
# image; then change the router healthcheck to a TCP check.

x-paas: &paas
  build: .
  image: paas:latest
  init: true
  restart: unless-stopped
  stop_signal: SIGTERM
  stop_grace_period: 10s

services:
  router:
    <<: *paas
    command: ["paas", "router", "--listen", "tcp/0.0.0.0:7447"]
    ports:
      - "127.0.0.1:7447:7447"
    healthcheck:
      test: ["CMD", "paas", "health", "router", "--connect", "tcp/127.0.0.1:7447", "--timeout", "1"]
      interval: 5s
      timeout: 4s
      retries: 5
      start_period: 10s

  planner:
    <<: *paas
    command: ["paas", "planner", "--connect", "tcp/router:7447"]
    environment:
      PAAS_PLANNER_LOG_LEVEL: info
    depends_on:
      router:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "paas", "health", "planner", "--local", "--connect", "tcp/router:7447", "--timeout", "1"]
      interval: 5s
      timeout: 4s
      retries: 5
      start_period: 20s
