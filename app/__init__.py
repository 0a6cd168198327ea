"""What people touch, in rooms by job:

- ``app.cli``: the ``lqrl-study`` command line, one module per command;
- ``app.console``: the experimenter console (and the trial review);
- ``app.participant``: the participant display and questionnaire;
- ``app.web``: who may reach the two web servers, and binding them;
- ``app.lab``: Lab Streaming Layer outlets;
- ``app.runtime``: what ``serve`` runs between the controller process and the UIs.

Nothing imports this package; it imports every package below it (docs/design.md §2).
"""
