"""Ctrl-C and SIGTERM handling (smoothcli.cli.batch.signals.StopSignals) with real signals.

In this process where the handler raises (during a write, or in a pool's parent); in a child process
where it ends the process (exit code, message, the on_stop callbacks). The end-to-end cases (a signal
mid-write of a real run, a parallel batch) are in tests/cli/test_cli_batch.py.
"""
import signal
import subprocess
import sys
import textwrap
import threading
import time

import pytest

from smoothcli.cli.batch.signals import StopSignals, Terminated, blocked, exit_code, stop_message

pytestmark = pytest.mark.skipif(not hasattr(signal, "pthread_sigmask"), reason="POSIX signals")


def to_me(sig):
    """Send ``sig`` to this thread (the main one): a signal sent to the process may be taken by another
    thread (numba's, the test runner's), which has it neither blocked nor interrupted."""
    signal.pthread_kill(threading.get_ident(), sig)


def default_handlers():
    """SIGINT and SIGTERM as a shell's foreground job has them (a background job inherits SIGINT ignored,
    and StopSignals rightly leaves an ignored signal alone)."""
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


@pytest.fixture(autouse=True)
def foreground():
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    default_handlers()
    yield
    for s, h in old.items():
        signal.signal(s, h)


def child(body):
    """Run ``body`` in a fresh interpreter; returns (exit code, stdout, stderr)."""
    code = "import os, signal, sys, time\nfrom smoothcli.cli.batch.signals import *\n" + textwrap.dedent(body)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                       preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    return p.returncode, p.stdout, p.stderr


@pytest.mark.parametrize("sig, exc, code", [(signal.SIGINT, KeyboardInterrupt, 130), (signal.SIGTERM, Terminated, 143)])
def test_a_signal_during_a_write_raises_and_the_old_handlers_come_back(sig, exc, code):
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    with StopSignals("smoothcli taubin") as signals:
        assert signal.getsignal(sig) != before[sig]
        with pytest.raises(exc) as raised:
            with signals.writing():
                to_me(sig)
                time.sleep(5)  # the handler raises before this ends
        assert type(raised.value) is exc and exit_code(raised.value) == code
        assert signals.signalled == sig
    assert {s: signal.getsignal(s) for s in before} == before


def test_nested_writes_count_and_an_ignored_signal_stays_ignored():
    old = signal.signal(signal.SIGTERM, signal.SIG_IGN)  # as under nohup
    try:
        with StopSignals() as signals:
            assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN
            with signals.writing(), signals.writing():
                pass
            with pytest.raises(KeyboardInterrupt):
                with signals.writing():
                    with signals.writing():
                        pass
                    to_me(signal.SIGINT)  # still inside the outer write
                    time.sleep(5)
            to_me(signal.SIGTERM)  # ignored: nothing happens
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGTERM, old)


def test_outside_the_main_thread_nothing_is_installed():
    seen = []

    def body():
        before = signal.getsignal(signal.SIGINT)
        with StopSignals():
            seen.append(signal.getsignal(signal.SIGINT) is before)

    t = threading.Thread(target=body)
    t.start()
    t.join()
    assert seen == [True]


@pytest.mark.parametrize("sig, code, word", [("SIGINT", 130, "interrupted"), ("SIGTERM", 143, "terminated")])
def test_outside_a_write_the_process_ends_at_once(sig, code, word):
    rc, out, err = child(f"""
        with StopSignals("smoothcli taubin") as s:
            s.on_stop(lambda: print("bar closed", flush=True))
            s.on_stop(lambda: 1 / 0)  # a failing callback does not stop the exit
            try:
                os.kill(os.getpid(), signal.{sig})
                time.sleep(5)
            finally:
                print("never: no clean-up code runs after a hard exit", flush=True)
    """)
    assert (rc, out, err) == (code, "bar closed\n", f"smoothcli taubin: {word}; no partial output left\n")


def test_a_supervisor_raises_on_the_first_signal_and_exits_on_the_second():
    rc, out, err = child("""
        with StopSignals("smoothcli noise") as s:
            with s.supervising():
                try:
                    os.kill(os.getpid(), signal.SIGTERM)
                    time.sleep(5)
                except Terminated:
                    print("raised: stopping the workers", flush=True)
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(5)
    """)
    assert (rc, out) == (130, "raised: stopping the workers\n")
    assert err == "smoothcli noise: interrupted; no partial output left\n"


def test_a_worker_exits_silently_unless_writing_and_then_raises_terminated():
    rc, out, err = child("""
        with StopSignals(worker=True) as s:
            try:
                with s.writing():
                    os.kill(os.getpid(), signal.SIGINT)
                    time.sleep(5)
            except Terminated:
                print("raised Terminated", flush=True)
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)
    """)
    assert (rc, out, err) == (128 + signal.SIGTERM, "raised Terminated\n", "")


def test_a_signal_while_blocked_is_delivered_on_leaving_the_block():
    order = []
    with StopSignals() as signals:
        with pytest.raises(Terminated):
            with signals.writing():
                with blocked():
                    to_me(signal.SIGTERM)
                    order.append("still running inside the block")
                order.append("never: delivered when leaving it")
    assert order == ["still running inside the block"]


def test_exit_codes_and_messages():
    assert (exit_code(Terminated()), exit_code(KeyboardInterrupt())) == (143, 130)
    assert stop_message("smoothcli cotangent", 143) == "smoothcli cotangent: terminated; no partial output left"
