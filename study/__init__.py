"""The protocol and its records: tasks and conditions, counterbalancing, the session manager,
the questionnaire, SQLite storage and export, and simulated studies (Section 6 and whole
simulated user studies), run on a Dask cluster (``engine``; distributed's internals only in
``dask_adapter``)."""
