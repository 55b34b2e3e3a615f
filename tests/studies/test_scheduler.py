"""`--scheduler` ends in bounded time with one line that says what is wrong (issue: hardening).
Every server here listens on the loopback address and stops with the test."""
import socket
import threading
import time

import pytest

from lumiscape.studies import study
from lumiscape.errors import InputError


@pytest.fixture
def short_timeouts(monkeypatch):
    monkeypatch.setattr(study, "CONNECT_TIMEOUT_S", 3.0)
    monkeypatch.setattr(study, "WORKER_WAIT_S", 3.0)


def _timed_error(address, match):
    t = time.perf_counter()
    with pytest.raises(InputError, match=match) as info:
        study.connect(scheduler=address)
    assert time.perf_counter() - t < 15.0
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("text", ["not a url", "http://host:80", "tcp://host", "tcp://:8786", "tcp://host:99999", ""])
def test_bad_addresses_are_refused_at_once(text):
    with pytest.raises(InputError, match="--scheduler"):
        study.scheduler_address(text)


def test_good_addresses():
    assert study.scheduler_address("127.0.0.1:8786") == "tcp://127.0.0.1:8786"
    assert study.scheduler_address("tls://example.org:8786") == "tls://example.org:8786"


class _Server:
    """A loopback TCP server for the test's lifetime: `reply(bytes_received)` gives what to send
    back to each connection (None: say nothing and hold it open)."""

    def __init__(self, reply):
        self.listener = socket.socket()
        self.listener.bind(("127.0.0.1", 0))
        self.listener.listen(8)
        self.listener.settimeout(0.2)
        self.port = self.listener.getsockname()[1]
        self.reply, self.held, self.stop = reply, [], threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        while not self.stop.is_set():
            try:
                conn, _ = self.listener.accept()
            except OSError:
                continue
            self.held.append(conn)
            conn.settimeout(0.5)
            try:
                data = conn.recv(4096)
            except OSError:
                data = b""
            answer = self.reply(data)
            if answer is not None:
                try:
                    conn.sendall(answer)
                except OSError:
                    pass

    def close(self):
        self.stop.set()
        self.thread.join()
        for conn in self.held:
            conn.close()
        self.listener.close()


def test_http_server_that_answers_400(short_timeouts):
    # What an HTTP server says to bytes it cannot parse; Dask reads its first 8 bytes as a length.
    server = _Server(lambda data: b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")
    try:
        _timed_error(f"tcp://127.0.0.1:{server.port}", "not a Dask scheduler|cannot connect|no Dask scheduler answered")
    finally:
        server.close()


def test_server_that_accepts_and_never_answers(short_timeouts):
    server = _Server(lambda data: None)
    try:
        _timed_error(f"tcp://127.0.0.1:{server.port}", "no Dask scheduler answered within|cannot connect")
    finally:
        server.close()


def test_nothing_listening(short_timeouts):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    _timed_error(f"tcp://127.0.0.1:{port}", "cannot connect|no Dask scheduler answered")


def test_scheduler_without_workers(short_timeouts):
    from distributed import LocalCluster

    with LocalCluster(n_workers=0, processes=False, dashboard_address=None, scheduler_port=0) as cluster:
        _timed_error(cluster.scheduler_address, "has no workers")
