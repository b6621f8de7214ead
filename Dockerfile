# The selos companion as a BlueOS extension. docs/BLUEOS.md explains every choice below
# and how to install the image from BlueOS's extension manager; tests/test_dockerfile.py
# checks the labels against BlueOS's rules and the command against the companion's own
# argument parser.
#
#   docker build -t selos:0.1.0 .          # the tag is the package's version (LABEL version)

FROM python:3.11-slim-bookworm

# The companion runs as this unprivileged user; the entry point hands it the /data bind.
RUN useradd --system --no-create-home --home-dir /data --shell /usr/sbin/nologin selos

# The package from this repository, in a virtual environment of its own.
COPY pyproject.toml README.md /src/
COPY companion /src/companion
COPY sim_bridge /src/sim_bridge
RUN python3 -m venv /opt/selos \
    && /opt/selos/bin/pip install --no-cache-dir /src \
    && rm -rf /src

# The configuration: the guidance and link settings (every key of missions/companion.yaml).
# What a ground station sets over MAVLink (the SEL_* parameters) is kept on the bind.
COPY missions/companion.yaml /etc/selos/companion.yaml
COPY deploy/blueos-entrypoint.sh /usr/local/bin/selos-entrypoint

ENV PATH=/opt/selos/bin:$PATH \
    PYTHONUNBUFFERED=1

# the operator's page and BlueOS's /register_service (host network: no port mapping)
EXPOSE 8780/tcp

# BlueOS's extension metadata (docs/BLUEOS.md "The labels"): strict JSON where JSON.
LABEL version="0.1.0"
LABEL permissions='{\
  "HostConfig": {\
    "NetworkMode": "host",\
    "Binds": ["/usr/blueos/extensions/selos:/data"]\
  }\
}'
LABEL type="tool"
LABEL tags='["navigation", "path-following", "guidance", "currents", "ardusub"]'
LABEL authors='[{"name": "selos maintainers", "email": "selos@users.noreply.github.com"}]'
LABEL company='{"name": "selos", "about": "Path following in currents for ArduSub vehicles", "email": "selos@users.noreply.github.com"}'
LABEL readme="https://raw.githubusercontent.com/selos/selos/{tag}/README.md"
LABEL links='{\
  "website": "https://github.com/selos/selos",\
  "support": "https://github.com/selos/selos/issues",\
  "documentation": "https://github.com/selos/selos/blob/main/docs/BLUEOS.md"\
}'
LABEL requirements="core >= 1.1"

# Against the autopilot through BlueOS's MAVLink router: its "Internal Link" TCP server on
# 127.0.0.1:5777 (the host network makes that the vehicle's own loopback). Logs rotated on
# the bind: a file per 30 minutes or 64 MB, the newest 24 kept (at most about 1.5 GB).
ENTRYPOINT ["selos-entrypoint"]
CMD ["selos-companion", "run", \
     "--connect", "tcp:127.0.0.1:5777", \
     "--config", "/etc/selos/companion.yaml", \
     "--params", "/data/params.yaml", \
     "--log-dir", "/data/logs", \
     "--log-max-mb", "64", "--log-max-minutes", "30", "--log-keep", "24", \
     "--http", "0.0.0.0:8780"]
