"""Web access: ``access`` (who may reach the two viser servers and what their pages may send:
the per-run token, Origin checks, the participant page's allow-list) and ``servers`` (binding
the two servers safely, and the watchdog of their send loops).

May import: the packages below ``app`` only.
"""
