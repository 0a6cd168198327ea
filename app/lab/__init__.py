"""The lab's other instruments: ``listeners`` (who else hears what the study records) and
``lsl`` (Lab Streaming Layer outlets of samples and markers for ``serve --lsl``).

May import: the packages below ``app`` only.
"""
