"""Every numba kernel is compiled when its module is imported (explicit signatures, on-disk
cache), never on a first call: a compilation takes seconds, and a first call may come in the
middle of the 1 kHz loop (a push, a trial start). And every kernel checks its indices: an array
of the wrong size raises IndexError instead of reading or writing past its end."""

import importlib
import pkgutil

import numpy as np
import pytest
from numba.core.registry import CPUDispatcher

PACKAGES = ("lqrl", "hardware", "study", "analysis", "app")


def _kernels():
    found = {}
    for pkg_name in PACKAGES:
        pkg = importlib.import_module(pkg_name)
        for info in pkgutil.walk_packages(pkg.__path__, prefix=f"{pkg_name}."):
            module = importlib.import_module(info.name)
            for name, obj in vars(module).items():
                if isinstance(obj, CPUDispatcher) and obj.__module__ == module.__name__:
                    found[f"{module.__name__}.{name}"] = obj
    return found


def test_every_kernel_is_compiled_ahead_for_exactly_its_signatures():
    kernels = _kernels()
    assert {"hardware.twin._advance", "lqrl.learning.eq9", "lqrl.strategies.base.eq12",
            "hardware.participants._realistic_torque"} <= set(kernels)
    for name, kernel in kernels.items():
        assert kernel.signatures, f"{name}: no signature given (it would compile on first call)"
        assert not kernel._can_compile, f"{name}: may still compile lazily"
        assert kernel.targetoptions.get("boundscheck"), f"{name}: compiled without boundscheck"


def test_a_short_array_is_an_index_error_not_a_read_past_its_end():
    from lqrl.strategies.base import eq12

    with pytest.raises(IndexError):
        eq12(np.ones((3, 6)), np.zeros(6), np.zeros(4), 1.0, np.empty(3))
