# hoexp: one image for every hoexp process (platform stand-in, analysis service, Dask workers).
# Build from the repository root:  docker build -f docker/Dockerfile -t hoexp .
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 \
    SDL_VIDEODRIVER=dummy SDL_AUDIODRIVER=dummy MPLBACKEND=Agg \
    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 NUMBA_NUM_THREADS=1

RUN useradd --create-home --uid 1000 hoexp
WORKDIR /opt/hoexp
COPY pyproject.toml README.md ./
COPY hoexp ./hoexp
COPY apps ./apps
COPY experiment_plans ./experiment_plans
# Editable install keeps experiment_plans/ beside the package, where hoexp looks for shipped plans.
RUN pip install --no-cache-dir -e . && mkdir -p /data/recordings /data/reports && chown -R hoexp /data
USER hoexp
VOLUME ["/data"]
ENTRYPOINT ["hoexp"]
CMD ["--help"]
