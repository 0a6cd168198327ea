"""The experimenter console (docs/design.md §3): ``page`` (the viser GUI: e-stop, status,
participant list, buttons), ``model`` (what it shows, as data), ``presence`` (one console at a
time, and the controller's heartbeat that follows it), ``desk`` (the session as the buttons
drive it), ``recorder`` (the 20 Hz thread that stores a running trial), ``review`` and
``review_view`` (a stored trial played back).

May import: ``app.participant`` (the console mirrors the participant's view), ``app.lab``,
``app.web``, and the packages below ``app``.
"""
