# hoexp: one image for every hoexp process (platform stand-in, analysis service, Dask workers).
# Build from the repository root:  docker build -f docker/Dockerfile -t hoexp .
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 \
    SDL_VIDEODRIVER=dummy SDL_AUDIODRIVER=dummy MPLBACKEND=Agg \
    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 NUMBA_NUM_THREADS=1

RUN useradd --create-home --uid 1000 hoexp
WORKDIR /opt/hoexp
COPY requirements ./requirements
# The tested install: every dependency from the lock (hashes checked), then hoexp as a wheel
# (the shipped plans travel as package data) without resolving anything.
RUN pip install --no-cache-dir -r requirements/lock.txt
COPY pyproject.toml README.md LICENSE ./
COPY hoexp ./hoexp
COPY apps ./apps
COPY experiment_plans ./experiment_plans
RUN pip install --no-cache-dir --no-deps --no-build-isolation . && mkdir -p /data/recordings /data/reports \
    && chown -R hoexp /data
USER hoexp
VOLUME ["/data"]
ENTRYPOINT ["hoexp"]
CMD ["--help"]
