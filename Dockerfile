# The catalogue service image: the API, the Celery workers (fragcat worker) and the reaper (fragcat beat).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1
WORKDIR /app

# libgl/libglib are not needed: matplotlib renders with Agg; trimesh/rtree need libspatialindex.
RUN apt-get update && apt-get install -y --no-install-recommends libspatialindex-dev \
    && rm -rf /var/lib/apt/lists/*

COPY pyproject.toml README.md ./
COPY fragmodel ./fragmodel
COPY services ./services
COPY migrations ./migrations
COPY alembic.ini ./
RUN pip install '.[service]' && useradd --create-home --uid 10001 fragcat \
    && mkdir -p /data/blobs && chown fragcat /data/blobs  # the named volume inherits this owner

USER fragcat
EXPOSE 8000
# Migrations are applied by the compose `migrate` service (fragcat db upgrade) before the API starts;
# fragcat finds alembic.ini and migrations/ in this working directory (the code is in site-packages).
CMD ["fragcat", "serve", "--host", "0.0.0.0", "--port", "8000"]
