"""Data access: plain keyword-only functions over a SQLAlchemy session.

Services raise the domain errors of :mod:`server.problems`; they never see a request.
"""
