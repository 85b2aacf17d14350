"""Shared fixtures: a private ROS domain with real node subprocesses per test."""
from __future__ import annotations

import pytest

from ros_harness import RosHarness


@pytest.fixture
def ros(tmp_path, request):
    harness = RosHarness(tmp_path)
    yield harness
    failed = getattr(request.node, 'rep_call', None)
    if failed is not None and failed.failed:
        for proc in harness.processes:
            print(f'--- {proc.log_path.name}\n{proc.log()}')
    harness.close()


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    setattr(item, f'rep_{report.when}', report)
