# PaaS on one host: the Zenoh router, the planner (scalable), one simulator scenario run (with LiDAR and
# camera), the agent pipeline, the perception, prediction and localization services and a recorder, each
# a `paas ...` command of the one project image.
#
#   docker compose up --build --exit-code-from simulator           # one closed-loop scenario, recorded
#   PAAS_SCENARIO=cut_in PAAS_SPEED_CAP=15 docker compose up --exit-code-from simulator
#   docker compose up -d --scale planner=3 router planner          # planner replicas share the queries
#   paas plan request.json --connect tcp/127.0.0.1:7447
#   paas up [--scenario NAME] [--scale planner=3]                   # the same file as local processes
#
# Variables: PAAS_SCENARIO (scenarios/<name>.yaml, default red_light_queue), PAAS_SPEED_CAP (that
# scenario's speed cap, m/s; `paas up` sets it from the scenario file), PAAS_SESSION (session id,
# default demo), PAAS_OUT (host folder for the recording <session>.mcap and <session>.results.json,
# default ./out; it must be writable by uid 10001, the image's user), PAAS_MAPS (the CARLA .xodr
# towns, default ../shared/maps/carla as in development), PAAS_PLANNER_TIMEOUT (s the pipeline waits
# for a plan before it brakes, default 0.3), PAAS_BASE_IMAGE (the image's base), PAAS_CPUS_ROUTER and
# PAAS_CPUS_PLANNER (CPU lists, e.g. 0, for the router's and the planner's processes, default empty: the
# scheduler's choice; one CPU for both cuts the planner's round trip on small VMs, see
# docs/planner-performance.md "Placement"; with planner replicas give the planner more CPUs).
# The router is a plain Zenoh router: it can be swapped for the eclipse/zenoh (zenohd) image; then
# change the router healthcheck to a TCP check.

x-paas: &paas
  build:
    context: .
    args:
      BASE_IMAGE: ${PAAS_BASE_IMAGE:-python:3.11-slim}
  image: paas:latest
  init: true
  restart: unless-stopped
  stop_signal: SIGTERM
  stop_grace_period: 10s

x-health: &health
  interval: 3s
  timeout: 3s
  retries: 10
  start_period: 60s

services:
  router:
    <<: *paas
    command: ["paas", "router", "--listen", "tcp/0.0.0.0:7447"]
    environment:
      PAAS_CPUS: ${PAAS_CPUS_ROUTER:-}
    ports:
      - "127.0.0.1:7447:7447"
    healthcheck:
      <<: *health
      test: ["CMD", "paas", "health", "router", "--connect", "tcp/127.0.0.1:7447", "--timeout", "1"]

  planner:
    <<: *paas
    command: ["paas", "planner", "--connect", "tcp/router:7447"]
    environment:
      PAAS_PLANNER_LOG_LEVEL: info
      PAAS_CPUS: ${PAAS_CPUS_PLANNER:-}
    depends_on:
      router:
        condition: service_healthy
    healthcheck:
      <<: *health
      test: ["CMD", "paas", "health", "planner", "--local", "--connect", "tcp/router:7447", "--timeout", "1"]

  recorder:
    <<: *paas
    # Every message of every session into one MCAP file; SIGTERM (compose down / stop) writes its summary.
    command: ["paas", "record", "/data/${PAAS_SESSION:-demo}.mcap", "--connect", "tcp/router:7447"]
    restart: "no" # a restart would replace the file; a SIGKILLed recording keeps every complete chunk
    volumes:
      - ${PAAS_OUT:-./out}:/data
    depends_on:
      router:
        condition: service_healthy
    healthcheck:
      <<: *health
      test: ["CMD", "paas", "health", "recorder", "--local", "--connect", "tcp/router:7447", "--timeout", "1"]

  simulator:
    <<: *paas
    # One scenario run on session PAAS_SESSION; it exits when the route ends and writes its scores.
    command:
      - paas
      - simulator
      - --connect
      - tcp/router:7447
      - --scenario
      - scenarios/${PAAS_SCENARIO:-red_light_queue}.yaml
      - --session
      - ${PAAS_SESSION:-demo}
      - --results
      - /data/${PAAS_SESSION:-demo}.results.json
      - --lidar # 32-channel LiDAR sweeps and front-camera JPEGs at 10 Hz, for the perception service
      - --camera
    restart: "no"
    environment:
      PAAS_MAPS_DIR: /maps
      PAAS_SIMULATOR_STARTUP_TIMEOUT_S: "300" # the agent starts after prediction and localization are up
    volumes:
      - ${PAAS_OUT:-./out}:/data
      - ${PAAS_MAPS:-../shared/maps/carla}:/maps:ro
    depends_on:
      planner:
        condition: service_healthy
      recorder:
        condition: service_healthy
    healthcheck:
      <<: *health
      test: ["CMD", "paas", "health", "simulator", "--local", "--connect", "tcp/router:7447", "--timeout", "1"]

  prediction:
    <<: *paas
    command: ["paas", "prediction", "--connect", "tcp/router:7447", "--session", "${PAAS_SESSION:-demo}"]
    depends_on:
      simulator:
        condition: service_healthy
    healthcheck:
      <<: *health
      test: ["CMD", "paas", "health", "prediction", "--local", "--connect", "tcp/router:7447", "--timeout", "1"]

  localization:
    <<: *paas
    # GNSS + IMU + speedometer -> the ego state estimate (EKF), every IMU sample.
    command: ["paas", "localization", "--connect", "tcp/router:7447", "--session", "${PAAS_SESSION:-demo}"]
    depends_on:
      simulator:
        condition: service_healthy
    healthcheck:
      <<: *health
      test: ["CMD", "paas", "health", "localization", "--local", "--connect", "tcp/router:7447", "--timeout", "1"]

  perception:
    <<: *paas
    # LiDAR sweeps -> detections + Kalman tracks; camera images -> the ego's traffic-light states.
    command: ["paas", "perception", "--connect", "tcp/router:7447", "--session", "${PAAS_SESSION:-demo}"]
    depends_on:
      simulator:
        condition: service_healthy
    healthcheck:
      <<: *health
      test: ["CMD", "paas", "health", "perception", "--local", "--connect", "tcp/router:7447", "--timeout", "1"]

  pipeline:
    <<: *paas
    # The agent: session inputs -> plan requests to the planner -> the ego's trajectory. It stays up after
    # the run, so the simulator is the one container that exits (`--exit-code-from simulator` stops the rest).
    command: ["paas", "pipeline", "--connect", "tcp/router:7447", "--session", "${PAAS_SESSION:-demo}"]
    environment:
      PAAS_PIPELINE_EXIT_WHEN_FINISHED: "false"
      PAAS_PIPELINE_SPEED_CAP: ${PAAS_SPEED_CAP:-10.0}
      PAAS_PIPELINE_PLANNER_TIMEOUT_S: ${PAAS_PLANNER_TIMEOUT:-0.3}
    restart: on-failure
    depends_on:
      planner:
        condition: service_healthy
      prediction:
        condition: service_healthy
      localization:
        condition: service_healthy
      perception:
        condition: service_healthy
    healthcheck:
      <<: *health
      test: ["CMD", "paas", "health", "pipeline", "--local", "--connect", "tcp/router:7447", "--timeout", "1"]
