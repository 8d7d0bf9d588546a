# flightstack: one image for every service (sitl, core, gcs); the command picks the subcommand.
FROM python:3.11-slim

# No compiler needed: every dependency ships wheels for linux/amd64 and arm64.
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 PYTHONUNBUFFERED=1

WORKDIR /src
COPY pyproject.toml README.md ./
COPY flightmath ./flightmath
COPY flightproto ./flightproto
COPY sitl ./sitl
COPY flightcore ./flightcore
COPY groundtools ./groundtools
COPY flightstack ./flightstack
COPY gcs ./gcs
RUN pip install . && rm -rf /src
# The HEALTHCHECK below: healthy only once the vehicle's own HEARTBEAT is heard (stdlib + pymavlink).
COPY docker/healthcheck.py /opt/flightstack/healthcheck.py

# Run as a user of its own; parameters and logs live in its home (a volume in compose).
# The data directory exists and is the user's before the volume is mounted on it (Docker copies the
# image's ownership into a fresh named volume; a missing mount point would be root's).
RUN useradd --create-home --uid 1000 flight && mkdir -p /home/flight/data && chown flight:flight /home/flight/data
USER flight
WORKDIR /home/flight
ENV XDG_DATA_HOME=/home/flight/data

# Instance I (sysid 1 + I) is $PX4_INSTANCE for the vehicle and the check alike (docker run -e PX4_INSTANCE=…).
# A container running only a sitl or a gcs (compose's) has no vehicle link of its own and is reported unhealthy;
# the check is for the containers that run a core (`up`, or compose's core services).
HEALTHCHECK --interval=10s --timeout=5s --start-period=30s --retries=3 \
    CMD ["python", "/opt/flightstack/healthcheck.py", "--within", "3"]

# `docker run --rm -it --network host IMAGE`: the simulator, the flight core and the ground station on PX4's
# ports (docker/README.md, "One line"); compose's services give their own command.
ENTRYPOINT ["flightstack"]
CMD ["up"]
