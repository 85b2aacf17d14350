"""Private ROS domain ids for runs that start nodes, so that parallel runs never cross-talk."""
from __future__ import annotations

import fcntl
import random
import tempfile
from pathlib import Path
from typing import IO

LOCK_DIR = Path(tempfile.gettempdir()) / 'fish_sim_domains'
#: Fast DDS derives UDP ports from the id; 1..200 keeps them all valid, 0 is the usual default.
DOMAIN_IDS = range(1, 201)


def claim_domain() -> tuple[int, IO]:
    """A domain id that no other live process on this machine holds, and the open lock file
    that holds it (closing the file, or the process ending, releases it)."""
    LOCK_DIR.mkdir(exist_ok=True)
    for domain in random.sample(list(DOMAIN_IDS), len(DOMAIN_IDS)):
        handle = open(LOCK_DIR / f'{domain}.lock', 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        return domain, handle
    raise RuntimeError('no free ROS domain id on this machine')
