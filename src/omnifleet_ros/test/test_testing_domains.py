"""unique_domain_id: processes running tests side by side never get the same ROS domain."""
from __future__ import annotations

import subprocess
import sys

from omnifleet_ros import testing

CLAIM = ('from omnifleet_ros.testing import unique_domain_id as u, _HELD_MAX as n; '
         'print(" ".join(str(u()) for _ in range(n)))')


def test_domains_held_here_are_not_handed_to_another_process():
    mine = {testing.unique_domain_id() for _ in range(testing._HELD_MAX)}
    assert len(mine) == testing._HELD_MAX
    out = subprocess.run([sys.executable, '-c', CLAIM], capture_output=True, text=True, timeout=60,
                         check=True).stdout
    theirs = {int(d) for d in out.split()}
    assert len(theirs) == testing._HELD_MAX and not mine & theirs
    assert all(d in testing._DOMAIN_POOL for d in mine | theirs)


def test_old_claims_are_released_for_reuse():
    first = testing.unique_domain_id()
    for _ in range(testing._HELD_MAX):
        testing.unique_domain_id()
    # `first` is no longer held by this process: another process can claim exactly it.
    probe = (f'import fcntl; f = open({str(testing.Path(testing.tempfile.gettempdir()))!r} + '
             f'"/omnifleet-ros-domain-{first}.lock", "a"); '
             'fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB); print("claimed")')
    out = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == 'claimed', out.stderr
