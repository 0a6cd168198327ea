"""What ``serve`` runs between the controller process and the two browser UIs: ``rooms`` (the
app's parts, assembled), ``keeper`` (the one ``ControllerProcess`` and the tee that shares it)
and ``publisher`` (the 60 Hz thread that feeds the views the controller's new samples).

May import: ``app.console``, ``app.participant``, ``app.lab``, ``app.web`` and the packages
below ``app``.
"""
