# hoexp: one image for every hoexp process (platform stand-in, analysis service, Dask workers).
# Build from the repository root:  docker build -f docker/Dockerfile -t hoexp .
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 \
    SDL_VIDEODRIVER=dummy SDL_AUDIODRIVER=dummy MPLBACKEND=Agg \
    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 NUMBA_NUM_THREADS=1

RUN useradd --create-home --uid 1000 hoexp
WORKDIR /opt/hoexp
COPY requirements ./requirements
# The tested install: exactly the lock's files (hashes checked, wheels only, no resolver decision:
# README "Set up and run"), then hoexp as a wheel (the shipped plans travel as package data)
# without resolving anything, then pip check.
RUN pip install --no-cache-dir --no-deps --require-hashes --only-binary :all: -r requirements/lock.txt
COPY pyproject.toml README.md LICENSE ./
COPY hoexp ./hoexp
COPY apps ./apps
COPY experiment_plans ./experiment_plans
RUN pip install --no-cache-dir --no-deps --no-build-isolation . && pip check && mkdir -p /data/recordings /data/reports \
    && chown -R hoexp /data
USER hoexp
VOLUME ["/data"]
ENTRYPOINT ["hoexp"]
CMD ["--help"]
