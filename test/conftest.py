"""Test-session set-up shared by every test directory.

ROS integration tests run real nodes over DDS. Each pytest run gets a ROS domain of its
own and stays on loopback, so concurrent runs (CI, a developer's shell) never hear each
other. The domain is reserved with an exclusive lock file held for the whole run: two
runs on one machine can never pick the same id. The values are set before any test
imports rclpy and are inherited by the node processes the tests start; the project's
Fast DDS profile binds every DDS socket to 127.0.0.1 (srm_stand.network, local mode).
"""

from __future__ import annotations

import atexit
import fcntl
import os
import random
import sys
import tempfile
from pathlib import Path

# Tests are imported with --import-mode=importlib (test files of the same name live in
# several package folders); their shared helpers (ros_util, analysis_synth, ...) are plain
# modules found on these paths.
_TEST_ROOT = Path(__file__).resolve().parent
_HELPER_DIRS = sorted(p for p in _TEST_ROOT.iterdir() if p.is_dir() and p.name.startswith('srm_'))
for _folder in (_TEST_ROOT, *_HELPER_DIRS):
    if str(_folder) not in sys.path:
        sys.path.insert(0, str(_folder))

# Held open (and locked) until the pytest process exits.
_DOMAIN_LOCK = None


def _reserve_domain() -> int:
    """Lock and return a free ROS domain id in 1..100 (valid FastDDS ids without port clashes)."""
    global _DOMAIN_LOCK  # noqa: PLW0603
    lock_dir = Path(tempfile.gettempdir()) / 'srm-stand-ros-domains'
    lock_dir.mkdir(exist_ok=True)
    ids = list(range(1, 101))
    random.SystemRandom().shuffle(ids)
    for domain in ids:
        handle = (lock_dir / f'{domain}.lock').open('w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _DOMAIN_LOCK = handle
        atexit.register(handle.close)  # released at exit, not left to the GC (ResourceWarning)
        return domain
    raise RuntimeError(f'no free ROS domain id in 1..100 (locks in {lock_dir})')


# Each pytest process (and each pytest-xdist worker: they inherit the controller's environment)
# reserves a domain of its own, so that parallel workers never hear each other's graphs.
if 'SRM_TEST_DOMAIN_ID' not in os.environ or (
    os.environ.get('PYTEST_XDIST_WORKER') and os.environ.get('SRM_TEST_DOMAIN_FROM') == 'conftest'
):
    os.environ['SRM_TEST_DOMAIN_ID'] = str(_reserve_domain())
    os.environ['SRM_TEST_DOMAIN_FROM'] = 'conftest'
os.environ['ROS_DOMAIN_ID'] = os.environ['SRM_TEST_DOMAIN_ID']
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
try:  # the project's local network mode: every DDS socket on 127.0.0.1 (docs/network.md)
    from srm_stand.network import NetworkConfig, configure_environment

    configure_environment(NetworkConfig(), os.environ)
except ImportError:  # srm_stand not importable (environment not sourced): rmw's LOCALHOST range
    pass
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
