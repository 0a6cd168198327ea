"""The report's methods paragraph says who took part: how many participants the objective
analysis used and the counts of their answers to the protocol's demographics, or that none were
recorded (issue 26)."""

import pytest
from an_synthetic import write_study

from analysis import pipeline
from analysis.load import load_study
from analysis.report import methods_text, write_report

SMALL = {"duration": 1.0, "fs": 100.0}
PEOPLE = {"P01": {"age_range": "18-24", "sex": "female"},
          "P02": {"age_range": "25-29", "sex": "male", "handedness": "right"},
          "P03": {"age_range": "18-24", "sex": "prefer not to say"},
          "P04": {"age_range": "25-29", "sex": "male", "handedness": "left"},
          "P05": {"age_range": "30-34", "sex": "female"}}


@pytest.fixture(scope="module")
def people_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("people")
    write_study(folder / "s.sqlite", n=5, synthetic=False, demographics=PEOPLE,
                skip=[("P05", "lqrl", "local")], **SMALL)
    return folder


def test_the_methods_count_the_analysed_participants_answers(people_dir):
    text = methods_text(load_study(people_dir))
    assert text.startswith(
        "Participants: 4 participants in the objective analysis; age range: 18-24 (2), "
        "25-29 (2); sex: female (1), male (2), not stated (1); handedness: right (1), "
        "left (1), not stated (2); hand used on the robot: not stated (4); technical "
        "background (engineering, science): not stated (4). Measures")  # P05: excluded


def test_without_answers_the_methods_say_none_were_recorded(study_dir):
    text = methods_text(load_study(study_dir))
    assert text.startswith("Participants: 5 simulated participants in the objective "
                           "analysis; demographics not recorded. Measures")


def test_the_report_carries_the_paragraph(people_dir, tmp_path):
    study = load_study(people_dir)
    files = write_report(study, pipeline.analyze(study), tmp_path / "report")
    assert "age range: 18-24 (2), 25-29 (2)" in files["report.html"].read_text()
