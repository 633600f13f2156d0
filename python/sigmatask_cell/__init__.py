"""sigmatask_cell: the reference server of the sigmatask cell protocol, version 1.

A robot-side process that serves a cell to `sigmatask run --cell remote.toml`:
the protocol (`protocol`), the server with its safety contract (`server`), the
interface a robot's backend implements (`backend`), a mock backend for tests
and demonstrations (`mock`, runnable as ``python3 -m sigmatask_cell.mock``) and
a backend for Universal Robots through ur_rtde (`ur_rtde_backend`, NOT YET RUN
ON HARDWARE: see docs/first-session-on-a-real-robot.md).

Standard library only; Python 3.9 or newer. The protocol is specified in
docs/cell-protocol.md, and docs/cell-protocol.schema.json is its schema.
"""

from .protocol import VERSION, CellError
from .backend import Backend, CancelToken
from .server import Server, ServeOptions

__all__ = ["VERSION", "CellError", "Backend", "CancelToken", "Server", "ServeOptions"]
