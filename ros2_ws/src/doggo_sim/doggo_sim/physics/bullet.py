"""PyBullet, imported and connected without its C-level banner lines reaching the terminal.

pybullet 3.2.7 prints ``pybullet build time: ...`` on stderr when its module initialises and
``argv[0]=`` on stdout for every ``connect``; both come from C ``printf``, which Python's
``sys.stdout`` redirection cannot catch.  ``wurlitzer.pipes`` captures them at the file
descriptors; anything else the C side prints there (a warning, an error) is passed on to
Python's stderr, so only the banner itself is dropped.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager

from wurlitzer import pipes

#: The banner lines pybullet prints on its own (dropped); every other line is passed on.
_BANNER_PREFIXES = ("pybullet build time:", "argv[0]=")


@contextmanager
def quiet_banner() -> Iterator[None]:
    """Run a pybullet import or connect with its banner lines dropped."""
    with pipes() as (out, err):
        yield
    for stream in (out, err):
        for line in stream.read().splitlines():
            if line.strip() and not line.startswith(_BANNER_PREFIXES):
                print(line, file=sys.stderr)


with quiet_banner():
    import pybullet as pb
    from pybullet_utils import bullet_client


def client(gui: bool = False) -> bullet_client.BulletClient:
    """A new PyBullet client (DIRECT, or GUI when asked), without the connect banner."""
    with quiet_banner():
        return bullet_client.BulletClient(connection_mode=pb.GUI if gui else pb.DIRECT)


__all__ = ["bullet_client", "client", "pb", "quiet_banner"]
