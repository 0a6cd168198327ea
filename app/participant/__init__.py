"""The participant's side: ``display`` (the view on its own viser server: the target, the
robot, the handle a person may drag on the twin), ``side`` (what the display says and when the
questionnaire is due) and ``questionnaire`` (Table 1's 7-point items as button rows).

May import: the packages below ``app`` only (never the console: the participant page can only
show, drag the twin's handle and answer the questionnaire).
"""
