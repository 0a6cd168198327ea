"""The wrist model a lab writes: a TOML file of its own device's numbers, checked in one line."""

import numpy as np
import pytest

from hardware.robots import owparams as ow
from hardware.robots.wrist_model import WristModel
from lqrl.errors import InputError


def test_a_toml_file_changes_only_what_it_names(tmp_path):
    path = tmp_path / "wrist.toml"
    path.write_text("gravity = 9.80\n[FE]\ncom = [0.0, 0.035, 0.002]\n")
    model = WristModel.from_toml(path)
    base = WristModel()
    assert model.gravity == 9.80 and model.com[1] == (0.0, 0.035, 0.002)
    assert model.com[0] == base.com[0] and model.mass == base.mass == tuple(ow.LINK_MASS)
    assert WristModel.of(None) == base and WristModel.of(model) is model


@pytest.mark.parametrize("text, says", [
    ("[PS]\nmass = -1.0\n", "PS.mass: must be > 0"),
    ("[PS]\ncom = [0.0, 0.1]\n", "PS.com: expected 3 numbers, got 2"),
    ("[PS]\ncom = 'up'\n", "PS.com: expected a list"),
    ("[XY]\nmass = 1.0\n", "XY: unknown key"),
    ("[RU]\nlength = 0.1\n", "RU.length: unknown key; allowed here: com, inertia"),
    ("[RU\n", "not valid TOML"),
    ("gravity = -9.81\n", "gravity: must be >= 0"),
])
def test_a_bad_file_is_one_line_that_names_it(text, says, tmp_path):
    path = tmp_path / "wrist.toml"
    path.write_text(text)
    with pytest.raises(InputError, match=says) as info:
        WristModel.from_toml(path)
    assert "\n" not in str(info.value) and path.name in str(info.value)


def test_a_model_made_in_code_is_held_to_the_files_rules():
    with pytest.raises(InputError, match="^wrist model: FE.mass: must be > 0, got -1.0$"):
        WristModel(mass=(1.0, -1.0, 1.0))
    with pytest.raises(InputError, match="^wrist model: RU.com: expected 3 numbers, got 2$"):
        WristModel(com=((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0)))
    with pytest.raises(InputError, match="mass and rotor must be 3 numbers"):
        WristModel(rotor=(0.0, 0.0))
    assert WristModel(mass=tuple(np.float64(m) for m in ow.LINK_MASS)) == WristModel()


def test_a_missing_file_is_one_line():
    with pytest.raises(InputError, match="cannot read"):
        WristModel.from_toml("/nonexistent/wrist.toml")


def test_the_params_the_kernels_take_hold_the_inertia_about_the_centre():
    m = WristModel()
    p = m.params()
    ic = m.inertia_about_centre()
    np.testing.assert_allclose(p[:3], [ic[0, 0, 0], ic[0, 1, 1], ic[0, 2, 2]])
    assert np.all(np.linalg.eigvalsh(ic) > 0)
