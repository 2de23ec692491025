# OIL server + PostgreSQL 16: `docker compose up`, then http://127.0.0.1:8000/docs
# Tokens: `docker compose exec server oil admin create-token --role admin --name me`
services:
  db:
    image: postgres:16
    environment:
      POSTGRES_USER: oil
      POSTGRES_PASSWORD: oil
      POSTGRES_DB: oil
    volumes:
      - oil-db:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U oil -d oil"]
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
      OIL_DATABASE_URL: postgresql+psycopg://oil:oil@db:5432/oil
    # migrates to the newest revision, then serves
    command: ["oil", "serve", "--host", "0.0.0.0", "--port", "8000"]
    ports:
      - "8000:8000"
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz')"]
      interval: 10s
      timeout: 5s
      retries: 5
    restart: unless-stopped

volumes:
  oil-db:
