"""The ``lqrl-study`` command line: ``main`` (the parser, ``build_parser``, and the exit codes:
0, 1 for a fault, 2 for the user's own mistake, 130 for Ctrl-C) and one module per command —
``serve``, ``analyze``, ``export`` (with ``export_bids``), ``power``, ``simulate`` (Section 6),
``simulate_study``, ``bench`` and ``bench_loop``. ``main`` imports a command's module only
when that command runs.

May import: the other rooms of ``app``, and every package below (``benchmarks``, ``analysis``,
``study``, ``hardware``, ``person``, ``lqrl``).
"""
