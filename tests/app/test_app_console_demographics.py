"""Registration at the console with the protocol's demographics (issue 26): the desk passes the
experimenter's choices to the store with the participant; none chosen is registration as
before; a value that is not a choice is refused in one line and nothing is registered."""

import pytest
from app_helpers import ThreadProcess

from app.runtime.keeper import ControllerKeeper
from app.runtime.rooms import StudyApp
from lqrl.errors import InputError
from study.protocol import PREFER_NOT, load_protocol
from study.session import SessionManager
from study.store import Store


@pytest.fixture
def app(tmp_path, protocol_file):
    store = Store(tmp_path / "s.sqlite", create=True, protocol=load_protocol(protocol_file))
    a = StudyApp(store, ControllerKeeper(lambda: ThreadProcess(speed=4.0)), SessionManager,
                 log=lambda m: None)
    a.start()
    yield a
    a.shutdown("test over")
    store.close()


def test_the_desk_stores_the_choices_with_the_participant(app):
    app.desk.register("P01", {"age_range": "25-29", "sex": "female",
                              "handedness": PREFER_NOT})
    people = app.desk.store.participants().set_index("participant")
    assert people.loc["P01", ["age_range", "sex"]].tolist() == ["25-29", "female"]
    assert people.loc["P01", ["handedness", "hand_used"]].isna().all()
    assert app.model.session_view()["participant"] == "P01"


def test_registration_without_demographics_works_as_before(app):
    app.desk.register("P02")
    assert app.desk.store.participants()[["sex", "age_range"]].isna().all(axis=None)
    assert app.model.session_view()["can_start"]


def test_a_value_that_is_not_a_choice_registers_nobody(app):
    with pytest.raises(InputError) as err:
        app.desk.register("P03", {"sex": "F"})
    assert "is not one of its choices" in str(err.value) and "\n" not in str(err.value)
    assert app.desk.store.participants().empty
    assert app.model.session_view()["participant"] is None
