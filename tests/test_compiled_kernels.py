"""Every numba kernel is compiled when its module is imported (explicit signatures, on-disk
cache), never on a first call: a compilation takes seconds, and a first call may come in the
middle of the 1 kHz loop (a push, a trial start). And every kernel checks its indices: an array
of the wrong size raises IndexError instead of reading or writing past its end."""

import importlib
import io
import pickle
import pkgutil

import numpy as np
import pytest
from numba import config as numba_config
from numba.core.registry import CPUDispatcher

PACKAGES = ("lqrl", "person", "hardware", "study", "analysis", "app")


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


@pytest.mark.skipif(numba_config.DISABLE_JIT, reason="NUMBA_DISABLE_JIT=1: the kernels run as "
                    "plain Python, nothing is compiled")
def test_every_kernel_is_compiled_ahead_for_exactly_its_signatures():
    kernels = _kernels()
    assert {"hardware._compiled.advance", "lqrl._compiled.eq9", "lqrl._compiled.eq12",
            "person.kernel.realistic_torque"} <= set(kernels)
    for name, kernel in kernels.items():
        assert kernel.signatures, f"{name}: no signature given (it would compile on first call)"
        assert not kernel._can_compile, f"{name}: may still compile lazily"
        assert kernel.targetoptions.get("boundscheck"), f"{name}: compiled without boundscheck"


def test_a_short_array_is_an_index_error_not_a_read_past_its_end():
    from lqrl._compiled import eq12

    with pytest.raises(IndexError):
        eq12(np.ones((3, 6)), np.zeros(6), np.zeros(4), 1.0, np.empty(3))


@pytest.mark.parametrize("name", ["lqrl", "share", "deform"])
def test_a_strategy_goes_to_the_controller_process_without_a_kernel(name):
    # the controller process receives its strategy pickled; a kernel pickled along with it
    # would be rebuilt there and compiled anew, seconds inside the 1 kHz loop
    from hardware.control.trial import build_strategy
    from study.protocol import load_protocol

    class NoKernels(pickle.Pickler):
        def reducer_override(self, obj):
            if isinstance(obj, CPUDispatcher):
                raise AssertionError(f"{name}: the pickled strategy holds kernel {obj}")
            return NotImplemented

    strategy = build_strategy(load_protocol().trial_spec(name, "global"))
    strategy.step(0.0, np.zeros(6), np.array([0.5, 0.2, 0.1]), 1e-3)
    NoKernels(io.BytesIO()).dump(strategy)
