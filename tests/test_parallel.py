"""Where tasks run: the local pool gives the same results as a serial loop, and reaching a Dask
scheduler is bounded (an address Dask cannot parse, or a port that accepts and never answers,
ends in one line instead of a traceback or a hang)."""

from __future__ import annotations

import socket
import threading

import pytest

from scenegen.errors import UavBenchError
from scenegen.run import parallel


def _square(x: int) -> int:
    return x * x


def test_each_on_the_local_pool_gives_every_result():
    got = dict(parallel.each(_square, [(k,) for k in range(5)]))
    assert got == {(k,): k * k for k in range(5)}


@pytest.mark.parametrize(
    "address,match",
    [
        ("foo://127.0.0.1:1", r"'foo://127.0.0.1:1' is not a Dask scheduler address \(unknown address scheme"),
        ("nonsense", r"--scheduler: 'nonsense' is not a Dask scheduler address \(missing port"),
    ],
)
def test_an_address_dask_cannot_parse_is_one_line(address, match):
    with pytest.raises(UavBenchError, match=match):
        with parallel.pool(scheduler=address):
            pass


@pytest.fixture
def silent_port():
    """A loopback port that accepts connections and never sends a byte."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    held = []
    stop = threading.Event()

    def accept():
        srv.settimeout(0.2)
        while not stop.is_set():
            try:
                held.append(srv.accept()[0])
            except OSError:
                continue

    t = threading.Thread(target=accept, daemon=True)
    t.start()
    yield srv.getsockname()[1]
    stop.set()
    t.join(2)
    for c in held:
        c.close()
    srv.close()


def test_a_scheduler_that_never_answers_is_refused_within_the_bound(silent_port, monkeypatch):
    monkeypatch.setattr(parallel, "CONNECT_TIMEOUT_S", 1.0)
    match = r"cannot reach the Dask scheduler 'tcp://127.0.0.1:\d+' \(no handshake within 1 s\)"
    with pytest.raises(UavBenchError, match=match):
        with parallel.pool(scheduler=f"tcp://127.0.0.1:{silent_port}"):
            pass
