"""Web access: ``access`` (who may reach the two viser servers and what their pages may send:
the per-run token, Origin checks, the participant page's allow-list), ``servers`` (binding
the two servers safely, and the watchdog of their send loops) and ``viser_adapter`` (every use
of viser's internals, and of websockets' inside viser's server: the only module that touches
them, each with a contract test).

May import: the packages below ``app`` only.
"""
