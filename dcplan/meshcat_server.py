"""The meshcat server that ``dcplan view`` starts: meshcat's own, with its web server on 127.0.0.1.

meshcat 0.3.2's ``ZMQWebSocketBridge`` binds its zmq socket to its ``host`` (127.0.0.1) but calls
tornado's ``app.listen(port)`` without an address, which listens on every interface (0.0.0.0 and
[::]): anyone who can reach the machine could open the viewer page and its WebSocket. Here the
web server listens on ``host`` only. Run as ``python -m dcplan.meshcat_server``: like meshcat's
server it prints ``zmq_url=...`` and ``web_url=...``, then serves until it is terminated.
"""

from __future__ import annotations

import warnings
from typing import Any

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)  # meshcat's server module warns on import
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

#: The only address the server listens on (web, WebSocket and zmq).
HOST = "127.0.0.1"


class LoopbackBridge(ZMQWebSocketBridge):  # type: ignore[misc]
    """meshcat's bridge whose web server (HTTP and WebSocket) listens on ``host`` only."""

    def make_app(self) -> Any:
        app = super().make_app()
        listen, host = app.listen, self.host

        def listen_on_host(port: int, **kwargs: Any) -> Any:
            return listen(port, address=host, **kwargs)

        app.listen = listen_on_host
        return app


def main() -> None:
    bridge = LoopbackBridge(host=HOST)
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
