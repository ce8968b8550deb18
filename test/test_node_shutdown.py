"""Recording faults against the running node, over DDS: whatever the recorder's state (a full
disk, a path no file can be made at, a healthy recording), the node keeps streaming, says so on
~/status, and SIGTERM ends it within 2 s (the test allows 2.5 s for a loaded machine)."""

import signal
import time

import pytest
from conftest import Harness, server_output, start_server
from test_recording_faults import fault_path, mount  # noqa: F401  (the fixture)

EXIT_WITHIN = 2.5  # s


def state_recording(h, timeout=5.0):
    """The `recording` value of the node's next `state` status."""
    seen = len(h.client.statuses)
    assert h.spin_until(lambda: any(s["event"] == "state" for s in h.client.statuses[seen:]),
                        timeout)
    return [s for s in h.client.statuses[seen:] if s["event"] == "state"][-1]["recording"]


@pytest.mark.parametrize("fault", ["existing file", "folder is a file", "read-only folder",
                                   "full disk", None])
def test_the_node_streams_reports_and_stops_whatever_the_recorder(ros, fault, tmp_path,
                                                                  mount):  # noqa: F811
    if fault == "full disk":  # 32 KiB: full after a few seconds of zstd-compressed setpoints
        path = mount("size=32k") / "run.mcap"
    else:
        path = tmp_path / "run.mcap" if fault is None else fault_path(fault, tmp_path, mount)
    server = start_server("shutdown", record=True, record_path=str(path), rate_hz=500.0)
    h = Harness(ros, "/shutdown")
    try:
        h.wait_ready()
        recording = state_recording(h)
        if fault == "full disk":  # fails once the disk is full (recording_failed, then state)
            assert h.spin_until(lambda: any(s["event"] == "state" and
                                            s["recording"].startswith("failed")
                                            for s in h.client.statuses), 60)
            recording = state_recording(h)
            assert "No space left" in recording, recording
        if fault is None:
            assert recording.startswith(str(path)), recording
        else:
            assert recording.startswith("failed"), recording
            if fault != "full disk":  # refused up front: the parameter and the file named
                assert "record_path" in recording and str(path) in recording, recording
        count = len(h.setpoints)
        h.spin(1.0)
        assert len(h.setpoints) > count + 200  # still streaming (500 Hz)
    finally:
        h.destroy()
        began = time.monotonic()
        server.send_signal(signal.SIGTERM)
        try:
            server.wait(timeout=30)
        finally:
            if server.poll() is None:
                server.kill()
        took = time.monotonic() - began
    output = server_output(server)
    assert server.returncode == 0, output
    assert took < EXIT_WITHIN, f"{took:.2f} s to stop after SIGTERM\n{output[-2000:]}"
    if fault is None:
        assert "recorded to" in output and "messages lost" not in output, output[-2000:]
