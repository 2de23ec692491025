"""The organic bind pipeline (erroneous-bind filter, fingerprints, coverage) as a package.

``config`` (parameters), ``queries`` (SQL), ``plan`` (per-plan memos: the neighbour
graph), ``vectors`` (bind vectors from SQL), ``statuses`` (status writes and stamps),
``cache`` (the accepted-bind cache), ``inputs`` (the filter's inputs from SQL or the
cache), ``examine`` (one examination), ``derived`` (fingerprints and coverage after a
change) and ``pipeline`` (:class:`~server.organic.pipeline.BindPipeline`, the object
``create_app`` builds and :mod:`server.services.ingest` drives).
"""
