# The OIL server image: `docker compose up` runs it against PostgreSQL 16.
# It installs the server extras only (no plots, no progress bars: docs/sdk.md, "Install").
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1

WORKDIR /app
COPY pyproject.toml README.md ./
COPY oil ./oil
COPY server ./server
COPY client ./client
COPY cli ./cli
COPY migrations ./migrations
RUN pip install ".[server]" && useradd --create-home oil
USER oil

EXPOSE 8000
# `oil serve` migrates the database to the newest revision, then serves.
CMD ["oil", "serve", "--host", "0.0.0.0", "--port", "8000"]
