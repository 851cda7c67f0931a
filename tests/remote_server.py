"""A real HTTP server on 127.0.0.1 serving a folder of shards, with faults to inject, and the
small synth set the remote tests serve (fixtures shared by the remote-shard test modules)."""

import functools
import http.server
import socket
import struct
import threading
import time
import types
from pathlib import Path

import pytest

from conftest import run_cli
from demon_data.shards import remote


class Files(http.server.SimpleHTTPRequestHandler):
    """Serves a folder; ``drops[name]`` counts the requests of ``name`` still to be cut off
    halfway (the full length announced, half of it sent), ``resets[name]`` those still to be
    answered by a TCP reset once the headers are sent; ``pauses[name]`` seconds pass before
    each 4 KiB of ``name`` (a slow server)."""

    drops: dict = {}
    resets: dict = {}
    pauses: dict = {}

    def log_message(self, *args):
        pass

    def copyfile(self, source, outputfile):
        name = Path(self.path).name
        if self.resets.get(name, 0) > 0:
            self.resets[name] -= 1
            self._reset()
            return
        if self.drops.get(name, 0) > 0:
            self.drops[name] -= 1
            data = source.read()
            outputfile.write(data[: len(data) // 2])
            outputfile.flush()
            self.close_connection = True
            self.connection.shutdown(2)
            return
        if name in self.pauses:
            while block := source.read(4096):
                time.sleep(self.pauses[name])
                outputfile.write(block)
            return
        super().copyfile(source, outputfile)

    def _reset(self):
        """Abort the connection: closed with a zero linger time, the peer gets a reset."""
        self.wfile.flush()
        self.connection.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        self.close_connection = True
        self.connection.shutdown(socket.SHUT_RD)


class Server(http.server.ThreadingHTTPServer):
    def handle_error(self, request, client_address):
        """A connection the test cut or reset on purpose fails on the server's side too: quiet."""


@pytest.fixture
def serve():
    """``serve(folder, drops={}, resets={}, pauses={})`` -> the URL of ``folder`` on a server
    started for the test."""
    servers = []

    def start(folder, drops=None, resets=None, pauses=None):
        faults = {"drops": dict(drops or {}), "resets": dict(resets or {}), "pauses": dict(pauses or {})}
        handler = type("Handler", (Files,), faults)
        server = Server(("127.0.0.1", 0), functools.partial(handler, directory=str(folder)))
        # shutdown() waits for the loop's next poll (every 0.5 s by default)
        threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True).start()
        servers.append(server)
        return f"http://127.0.0.1:{server.server_address[1]}/"

    yield start
    for server in servers:
        server.shutdown()
        server.server_close()


@pytest.fixture(autouse=True)
def no_backoff(monkeypatch):
    """Tries follow one another at once: how often a fetch is tried and what a failure names do
    not depend on the pause between tries (0.2 s, doubling)."""
    monkeypatch.setattr(remote, "time", types.SimpleNamespace(sleep=lambda seconds: None))


@pytest.fixture(scope="module")
def synth_set(tmp_path_factory):
    out = tmp_path_factory.mktemp("remote") / "set"
    assert run_cli("synth", "--n", 8, "--size", "64x48", "--samples-per-shard", 4, "--out", out,
                   "--workers", 0, "--quiet") == 0
    return out
