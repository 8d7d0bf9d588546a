# flightstack in containers: a zenoh router and one vehicle (sitl + core) with the ground station.
#   python3 docker/make_credentials.py                 # once: the zenoh users and passwords, in docker/secrets/
#   docker compose -f docker/compose.yaml up --build
# then open the link `docker compose logs gcs` prints (http://127.0.0.1:8080/?token=…). A second vehicle: add --profile fleet (see docker/README.md).
# Every zenoh session logs in to the router, and only a vehicle may publish under its own keys (zenoh.json5).
name: flightstack

x-flightstack: &flightstack
  image: flightstack:latest
  restart: unless-stopped

services:
  zenoh:
    image: eclipse/zenoh:1.10.2  # the official router image, the version of the eclipse-zenoh the project uses
    command: ["-c", "/etc/zenoh/zenoh.json5"]
    volumes:
      - ./zenoh.json5:/etc/zenoh/zenoh.json5:ro
    secrets: [zenoh-users]  # /run/secrets/zenoh-users: the users and passwords it accepts
    ports:
      - "127.0.0.1:7447:7447"  # zenoh clients on the host log in here (secrets/viewer.json5) and read every vehicle

  sitl:
    <<: *flightstack
    build:
      context: ..
      dockerfile: docker/Dockerfile
    command: ["sitl", "--instance", "0", "--speed", "1", "--host", "0.0.0.0"]
    healthcheck:
      disable: true  # the image's check listens for a vehicle's HEARTBEAT: the core's, checked there

  core:
    <<: *flightstack
    depends_on: [sitl, zenoh]
    command: ["core", "--instance", "0", "--sim-host", "sitl",
              "--mavlink-host", "0.0.0.0", "--mavlink-remote", "host.docker.internal",
              "--zenoh-mode", "client", "--zenoh-connect", "tcp/zenoh:7447"]
    environment:
      FLIGHTSTACK_ZENOH_CONFIG: /run/secrets/zenoh-vehicle-1  # logs in as vehicle-1: publishes flightstack/1/**
    secrets: [zenoh-vehicle-1]
    extra_hosts:
      - "host.docker.internal:host-gateway"  # the vehicle sends to QGroundControl (14550) and MAVSDK (14540) there
    ports:
      - "127.0.0.1:18570:18570/udp"  # the GCS link: QGroundControl on the host speaks to it, and is answered
      - "127.0.0.1:14580:14580/udp"  # the API link: MAVSDK / pymavlink on the host
    volumes:
      - core-data:/home/flight/data  # parameters and logs, per instance

  gcs:
    <<: *flightstack
    depends_on: [zenoh, core]
    healthcheck:
      disable: true  # no vehicle link of its own: the cores are checked
    command: ["gcs", "--host", "0.0.0.0", "--port", "8080", "--select", "1",
              "--mavlink-host", "core", "--mavlink-host", "2=core-1",
              "--zenoh-mode", "client", "--zenoh-connect", "tcp/zenoh:7447"]
    environment:
      FLIGHTSTACK_ZENOH_CONFIG: /run/secrets/zenoh-gcs  # logs in as gcs: reads every vehicle, publishes nothing
    secrets: [zenoh-gcs]
    ports:
      - "127.0.0.1:8080:8080"  # the page, on the host's loopback only

  # A second vehicle (instance 1, sysid 2): docker compose -f docker/compose.yaml --profile fleet up
  sitl-1:
    <<: *flightstack
    profiles: [fleet]
    command: ["sitl", "--instance", "1", "--speed", "1", "--host", "0.0.0.0",
              "--home", "47.397742,8.545660,488"]
    healthcheck:
      disable: true

  core-1:
    <<: *flightstack
    profiles: [fleet]
    depends_on: [sitl-1, zenoh]
    command: ["core", "--instance", "1", "--sim-host", "sitl-1", "--home", "47.397742,8.545660,488",
              "--mavlink-host", "0.0.0.0", "--mavlink-remote", "host.docker.internal",
              "--zenoh-mode", "client", "--zenoh-connect", "tcp/zenoh:7447"]
    environment:
      FLIGHTSTACK_ZENOH_CONFIG: /run/secrets/zenoh-vehicle-2  # sysid 2: publishes flightstack/2/**
      PX4_INSTANCE: "1"  # the image's healthcheck asks instance 1's onboard link (--instance wins for the core)
    secrets: [zenoh-vehicle-2]
    extra_hosts:
      - "host.docker.internal:host-gateway"
    ports:
      - "127.0.0.1:18571:18571/udp"
      - "127.0.0.1:14581:14581/udp"
    volumes:
      - core-data:/home/flight/data

volumes:
  core-data:

# Written by docker/make_credentials.py (docker/README.md, "Credentials"); each service sees only its own.
secrets:
  zenoh-users:
    file: ./secrets/users
  zenoh-vehicle-1:
    file: ./secrets/vehicle-1.json5
  zenoh-vehicle-2:
    file: ./secrets/vehicle-2.json5
  zenoh-gcs:
    file: ./secrets/gcs.json5
