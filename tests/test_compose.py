"""docker-compose.yml wiring (Docker does not run here: the file is parsed and checked)."""

from __future__ import annotations

from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def _compose() -> dict:
    return yaml.safe_load((ROOT / "docker-compose.yml").read_text())


def test_db_service_is_postgres_16_with_healthcheck_and_volume():
    c = _compose()
    db = c["services"]["db"]
    assert db["image"].startswith("postgres:16")
    assert "pg_isready" in " ".join(db["healthcheck"]["test"])
    (mount,) = db["volumes"]
    volume, target = mount.split(":", 1)
    assert target == "/var/lib/postgresql/data" and volume in c["volumes"]


def test_server_waits_for_healthy_db_migrates_and_serves_on_8000():
    c = _compose()
    server, db = c["services"]["server"], c["services"]["db"]
    assert server["depends_on"]["db"]["condition"] == "service_healthy"
    dockerfile = ROOT / server["build"].get("dockerfile", "Dockerfile")
    assert dockerfile.is_file() and "oil serve" in " ".join(
        ln for ln in dockerfile.read_text().splitlines() if ln.startswith("CMD")
    ).replace('", "', " ")
    assert server["command"][:2] == ["oil", "serve"]  # `oil serve` migrates, then serves
    assert "8000:8000" in server["ports"]
    url = server["environment"]["OIL_DATABASE_URL"]
    env = db["environment"]
    assert url == (
        f"postgresql+psycopg://{env['POSTGRES_USER']}:{env['POSTGRES_PASSWORD']}"
        f"@db:5432/{env['POSTGRES_DB']}"
    )


def test_server_url_is_accepted_by_the_settings(monkeypatch):
    from sqlalchemy.engine import make_url

    from server.settings import Settings

    url = _compose()["services"]["server"]["environment"]["OIL_DATABASE_URL"]
    monkeypatch.setenv("OIL_DATABASE_URL", url)
    settings = Settings()
    assert settings.database_url == url
    assert make_url(settings.database_url).get_backend_name() == "postgresql"
