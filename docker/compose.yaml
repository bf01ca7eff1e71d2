# The station's services. The loop and the console run on the host (they need the display and
# the stick) and reach these services through the zenoh router on 127.0.0.1:7447:
#   hoexp console PLAN --zenoh-config docker/config/zenoh-client.json5
# Every port is published on the host's loopback only.
name: hoexp

x-hoexp: &hoexp
  image: hoexp:latest
  build: {context: .., dockerfile: docker/Dockerfile}
  volumes:
    - recordings:/data/recordings
    - reports:/data/reports
    - ./config:/config:ro
  environment:
    HOEXP_ZENOH_CONFIG: /config/zenoh-service.json5
  restart: unless-stopped

services:
  zenoh-router:
    image: eclipse/zenoh:1.10.2
    command: ["--config", "/config/zenoh-router.json5"]
    volumes: ["./config:/config:ro"]
    ports: ["127.0.0.1:7447:7447"]
    restart: unless-stopped

  platform:
    <<: *hoexp
    command: ["platform", "roggenkamper2016_yaw"]
    depends_on: [zenoh-router]

  analysis-service:
    <<: *hoexp
    command: ["analysis-service", "--out", "/data/reports/live", "--recordings", "/data/recordings"]
    depends_on: [zenoh-router]

  dask-scheduler:
    <<: *hoexp
    entrypoint: ["dask", "scheduler"]
    command: ["--host", "0.0.0.0", "--port", "8786", "--no-dashboard"]
    ports: ["127.0.0.1:8786:8786"]

  dask-worker:
    <<: *hoexp
    entrypoint: ["dask", "worker"]
    command: ["tcp://dask-scheduler:8786", "--nthreads", "1", "--nworkers", "2", "--no-dashboard"]
    depends_on: [dask-scheduler]

volumes:
  recordings:
  reports:
