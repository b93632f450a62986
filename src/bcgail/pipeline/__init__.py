"""The experiment pipeline: one training run from a config (``training``), continuing a
finished one (``extend``), suites of runs (``suite``, ``runner``), their reports
(``reporting``) and archives (``archive``)."""
