"""A raw protocol client for the tests."""

import json
import socket
import threading
import time


class Client:
    def __init__(self, address, token="", hello=True, seed=None):
        host, _, port = address.rpartition(":")
        self.sock = socket.create_connection((host, int(port)), timeout=5)
        self.file = self.sock.makefile("rb")
        self.next_id = 1
        self.beating = None
        if hello:
            self.welcome = self.request("hello", {"protocol": 1, "token": token, "client": "test", "seed": seed})

    def send(self, message):
        self.sock.sendall((json.dumps(message) + "\n").encode())

    def send_raw(self, data):
        self.sock.sendall(data)

    def read(self):
        line = self.file.readline()
        return json.loads(line) if line else None

    def request(self, op, args=None):
        request_id = self.next_id
        self.next_id += 1
        message = {"id": request_id, "op": op}
        if args is not None:
            message["args"] = args
        self.send(message)
        return self.read()

    def start_heartbeat(self, every=0.05):
        self.beating = threading.Event()
        self.beating.set()

        def beat():
            while self.beating.is_set():
                try:
                    self.send({"op": "heartbeat"})
                except OSError:
                    return
                time.sleep(every)
        threading.Thread(target=beat, daemon=True).start()

    def stop_heartbeat(self):
        if self.beating is not None:
            self.beating.clear()

    def close(self):
        self.stop_heartbeat()
        try:
            self.file.close()
            self.sock.close()
        except OSError:
            pass


def script(name):
    """The module `scripts/NAME.py` of the repository, imported."""
    import importlib
    import sys
    from pathlib import Path

    folder = str(Path(__file__).resolve().parents[2] / "scripts")
    sys.path.insert(0, folder)
    try:
        return importlib.import_module(name)
    finally:
        sys.path.remove(folder)


def quaternion(axis, angle):
    """The unit quaternion (w, x, y, z) of a turn by `angle` about `axis`."""
    import math

    n = math.sqrt(sum(a * a for a in axis))
    s = math.sin(angle / 2) / n
    return [math.cos(angle / 2), axis[0] * s, axis[1] * s, axis[2] * s]
