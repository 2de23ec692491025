# The OIL server image: `docker compose up` runs it against PostgreSQL 16; alone it
# serves an SQLite database in the /data volume (`docker run -v oil-data:/data ...`).
# It installs the server extras only (no plots, no progress bars: docs/sdk.md, "Install"),
# at the versions pinned in constraints.txt (tools/constraints.py). For a byte-identical
# base, pin its digest too: FROM python:3.11.11-slim-bookworm@sha256:<digest>.
FROM python:3.11.11-slim-bookworm

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    OIL_DATABASE_URL=sqlite:////data/oil.db \
    OIL_WORKERS=1

WORKDIR /app
COPY pyproject.toml README.md constraints.txt ./
COPY oil ./oil
COPY server ./server
COPY client ./client
COPY cli ./cli
COPY migrations ./migrations
RUN pip install -c constraints.txt ".[server]" \
    && useradd --create-home oil \
    && mkdir -p /data && chown oil:oil /data
USER oil
VOLUME /data

EXPOSE 8000
# `oil serve` checks the settings and the database, migrates, then serves
# ($OIL_WORKERS worker processes).
CMD ["oil", "serve", "--host", "0.0.0.0", "--port", "8000"]
