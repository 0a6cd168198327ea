"""Random junk into the command line's parser (issue 27): every command's options with random
values, and random words. The parser returns its namespace, or exits 2 with one line on
stderr; never a traceback."""

import argparse

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.cli.main import build_parser

PARSER = build_parser()
COMMANDS = {name: sub for action in PARSER._actions
            if isinstance(action, argparse._SubParsersAction)
            for name, sub in action.choices.items()}
OPTIONS = {name: [o for a in sub._actions for o in a.option_strings if o not in ("-h", "--help")]
           for name, sub in COMMANDS.items()}

values = st.one_of(
    st.text(max_size=20).filter(lambda t: t not in ("-h", "--help")),
    st.integers(-10**30, 10**30).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["0", "-1", "1e400", "nan", "inf", "6,12", "2,", ",", "foo://bar",
                     "tcp://127.0.0.1:1", "hold=1.0,0.6", "x=1", "study", "twin", "", "9" * 5000]))


@settings(max_examples=400, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_the_parser_takes_any_junk(capsys, data):
    capsys.readouterr()  # what an earlier example left
    command = data.draw(st.sampled_from(sorted(COMMANDS)))
    argv = [command]
    for _ in range(data.draw(st.integers(0, 6))):
        if OPTIONS[command] and data.draw(st.booleans()):
            argv.append(data.draw(st.sampled_from(OPTIONS[command])))
        argv.append(data.draw(values))
    try:
        args = PARSER.parse_args(argv)
    except SystemExit as exc:
        err = capsys.readouterr().err
        assert exc.code == 2, (argv, err)
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, (argv, err)
        assert len(err) < 600, (argv, err)
        return
    assert args.command == command


@pytest.mark.parametrize("argv", [
    ["serve", "--console-port", "70000"], ["serve", "--participant-port", "0"],
    ["bench", "--loop", "--seconds", "inf"], ["power", "--design", "x", "--alpha", "nan"],
    ["simulate", "study", "--seed", str(2**64)], ["power", "--simulate", "--pool", "100000"],
])
def test_out_of_range_options_are_refused_by_the_parser(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        PARSER.parse_args(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and len(err.strip().splitlines()) == 1
