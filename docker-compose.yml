# OIL server + PostgreSQL 16: `OIL_DB_PASSWORD=... docker compose up`, then
# http://127.0.0.1:8000/docs (docs/operations.md, "Docker").
# Credentials come from the environment (or a `.env` file beside this one, not committed);
# compose refuses to start without OIL_DB_PASSWORD. The port is published on 127.0.0.1
# only: put a reverse proxy in front to serve other hosts (or set OIL_BIND=0.0.0.0).
# Tokens: `docker compose exec server oil admin create-token --role admin --name me`
services:
  db:
    image: postgres:16.6-bookworm
    environment:
      POSTGRES_USER: ${OIL_DB_USER:-oil}
      POSTGRES_PASSWORD: ${OIL_DB_PASSWORD:?set OIL_DB_PASSWORD (environment or .env)}
      POSTGRES_DB: ${OIL_DB_NAME:-oil}
    volumes:
      - oil-db:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U $${POSTGRES_USER} -d $${POSTGRES_DB}"]
      interval: 5s
      timeout: 5s
      retries: 10
      start_period: 10s
    restart: unless-stopped

  server:
    build:
      context: .
      dockerfile: Dockerfile
    depends_on:
      db:
        condition: service_healthy
    environment:
      OIL_DATABASE_URL: postgresql+psycopg://${OIL_DB_USER:-oil}:${OIL_DB_PASSWORD:?set OIL_DB_PASSWORD (environment or .env)}@db:5432/${OIL_DB_NAME:-oil}
      OIL_WORKERS: ${OIL_WORKERS:-2}
      OIL_LOG_FORMAT: ${OIL_LOG_FORMAT:-json}
    # checks the settings and the database, migrates to the newest revision, then serves
    command: ["oil", "serve", "--host", "0.0.0.0", "--port", "8000"]
    ports:
      - "${OIL_BIND:-127.0.0.1}:${OIL_PORT:-8000}:8000"
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/readyz')"]
      interval: 10s
      timeout: 5s
      retries: 5
    restart: unless-stopped

volumes:
  oil-db:
