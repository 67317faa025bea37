"""Interrupts land at safe points."""

import os
import signal

import pytest

from workbench.core import interrupt


@pytest.fixture(autouse=True)
def handlers():
    interrupt.clear()
    previous = interrupt.install()
    yield
    interrupt.restore(previous)
    interrupt.clear()


def test_signal_inside_a_deferred_block_is_raised_after_it():
    done = []
    with pytest.raises(KeyboardInterrupt):
        with interrupt.deferred():
            os.kill(os.getpid(), signal.SIGTERM)
            done.append("write finished")
    assert done == ["write finished"]


def test_nested_blocks_raise_once_at_the_outer_end():
    done = []
    with pytest.raises(KeyboardInterrupt):
        with interrupt.deferred():
            with interrupt.deferred():
                os.kill(os.getpid(), signal.SIGINT)
                done.append("inner")
            done.append("outer")
    assert done == ["inner", "outer"]


def test_signal_outside_raises_at_once_and_is_recorded():
    with pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGTERM)  # the handler runs before the next bytecode
    assert interrupt.requested()


def test_swallowed_interrupt_is_caught_at_the_next_check():
    try:
        os.kill(os.getpid(), signal.SIGTERM)
    except KeyboardInterrupt:
        pass  # as a library callback might do
    with pytest.raises(KeyboardInterrupt):
        interrupt.check()
    interrupt.clear()
    interrupt.check()  # nothing recorded: no raise
