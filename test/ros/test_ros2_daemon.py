"""The real ``ros2`` CLI's daemon: a test session stops the one its CLI calls started.

``ros2 topic list`` / ``ros2 topic echo`` without ``--no-daemon`` start a ``ros2-daemon`` process for
the session's ROS_DOMAIN_ID that outlives the command; before ``ros2_env`` stopped it at teardown,
every run left one behind. The outer test runs a whole pytest session (the inner test, which
starts a daemon through the real CLI) in a child process and checks that, once that session has
ended, no daemon of its domain is left.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from ros_testing import ros2_daemon_pids, stop_ros2_daemon

REPO = Path(__file__).resolve().parents[2]
#: set only in the child session: where the inner test writes the domain its daemon served
PROBE_OUT = "RADARSFD_TEST_DAEMON_PROBE_OUT"


@pytest.mark.skipif(PROBE_OUT not in os.environ, reason="run by test_a_session_leaves_no_ros2_daemon_behind")
def test_inner_the_cli_starts_a_daemon_for_the_domain(ros2_env):
    """(Child session only.) A CLI verb without --no-daemon leaves a daemon serving this domain."""
    out = subprocess.run(["ros2", "topic", "list"], env=ros2_env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    domain = ros2_env["ROS_DOMAIN_ID"]
    assert ros2_daemon_pids(domain), "ros2 topic list started no daemon: this test would prove nothing"
    Path(os.environ[PROBE_OUT]).write_text(domain)


def test_a_session_leaves_no_ros2_daemon_behind(ros2_env, tmp_path):
    # this session's own daemon (if an earlier test started one) goes first, so a child that happens
    # to draw the same domain id (pid % 100) does not find one "already running" and keep it
    assert not stop_ros2_daemon(ros2_env)
    probe = tmp_path / "domain"
    env = dict(os.environ, **{PROBE_OUT: str(probe)})
    child = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:randomly",
                            f"{Path(__file__).relative_to(REPO)}::test_inner_the_cli_starts_a_daemon_for_the_domain"],
                           cwd=REPO, env=env, capture_output=True, text=True, timeout=900)
    assert child.returncode == 0, child.stdout[-3000:] + child.stderr[-3000:]
    assert "1 passed" in child.stdout and "error" not in child.stdout.lower(), child.stdout[-3000:]
    domain = probe.read_text()
    assert ros2_daemon_pids(domain) == [], f"the child session left its ros2 daemon (domain {domain}) running"
