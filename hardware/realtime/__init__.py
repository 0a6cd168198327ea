"""The 1 kHz loop of ``serve`` in its own process: ``process`` (``ControllerProcess``, the
parent's side), ``loop`` (the child's loop), ``status`` (the status block they share),
``ring`` (the shared-memory ring of samples) and ``children`` (how child processes are
started: out of Ctrl-C's reach, forked from one fork server).

May import: ``hardware.control``, ``hardware.robots``, ``hardware.safety``, ``person``,
``lqrl``.
"""
