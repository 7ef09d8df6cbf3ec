"""hw/transport.py: the reader thread on a tty (poll + VMIN) and on a port without a fd."""
import os
import pty
import sys
import threading
import time
import tty

import pytest

from trampoline_quadruped.hw.transport import SerialTransport


def _wait(cond, timeout_s=3.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and not cond():
        time.sleep(0.01)
    return cond()


def test_port_without_a_file_descriptor_uses_pyserials_reads():
    got = []
    t = SerialTransport('loop://', 115200, got.append).start()
    try:
        assert t.wait_connected(3.0)
        assert t.write(b'hello')
        assert _wait(lambda: b''.join(got) == b'hello')
    finally:
        t.close()
    assert t.state == 'closed'


def test_tty_reader_wakes_once_a_whole_frame_is_there_and_sees_the_device_go():
    master, slave = pty.openpty()
    tty.setraw(slave)
    got = []
    t = SerialTransport(os.ttyname(slave), 115200, got.append, min_read=5,
                        backoff_min_s=0.05).start()
    try:
        assert t.wait_connected(3.0)
        os.write(master, b'abc')
        time.sleep(0.3)
        assert got == []                    # VMIN 5: three bytes do not wake the reader
        os.write(master, b'de')
        assert _wait(lambda: got == [b'abcde'])
        os.write(master, b'0123456789')
        assert _wait(lambda: b''.join(got) == b'abcde0123456789')
        os.close(master)                    # the device goes away
        assert _wait(lambda: t.disconnects >= 1 and t.state != 'connected')
        assert 'read failed' in t.last_error or 'cannot open' in t.last_error
    finally:
        t.close()
        os.close(slave)


def test_min_read_out_of_range_is_a_clear_error():
    with pytest.raises(ValueError, match='min_read must be 1..255'):
        SerialTransport('loop://', 115200, lambda d: None, min_read=0)


def test_a_driver_changes_the_wake_up_size_between_reads():
    master, slave = pty.openpty()
    tty.setraw(slave)
    got = []
    t = None

    def on_data(data):
        got.append(data)
        t.set_min_read(8 if len(got) == 1 else 1)   # after the first read: wait for 8
    t = SerialTransport(os.ttyname(slave), 115200, on_data, min_read=2).start()
    try:
        assert t.wait_connected(3.0)
        os.write(master, b'ab')
        assert _wait(lambda: got == [b'ab'])
        assert t.status()['min_read'] == 8
        os.write(master, b'cdefg')
        time.sleep(0.3)
        assert got == [b'ab']                 # 5 of 8 bytes: still waiting
        os.write(master, b'hij')
        assert _wait(lambda: got == [b'ab', b'cdefghij'])
        os.write(master, b'k')                # back to 1: one byte wakes it
        assert _wait(lambda: got[-1:] == [b'k'])
        assert t.reads == 3 and t.status()['reads'] == 3
        with pytest.raises(ValueError, match='min_read must be 1..255'):
            t.set_min_read(256)
    finally:
        t.close()
        os.close(slave)


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='prctl(PR_SET_NAME)')
def test_reader_threads_carry_their_names_in_the_kernel():
    # top -H, ps -L and tools/thread_cpu.py show which driver's thread uses the CPU
    from trampoline_quadruped.hw.threads import name_os_thread, os_thread_name

    def comm(tid):
        with open(f'/proc/self/task/{tid}/comm') as f:
            return f.read().strip()

    ports = [SerialTransport('loop://', 115200, lambda data: None, name=name).start()
             for name in ('servo_bus_driver', 'foot_switch_driver', 'imu_driver')]
    try:                        # started together: each one named (the first loads libc)
        assert all(t.wait_connected(3.0) for t in ports)
        assert [comm(t._thread.native_id) for t in ports] == [
            'servo_bus-rx', 'foot_switch-rx', 'imu-rx']
    finally:
        for t in ports:
            t.close()
    assert os_thread_name('servo_bus_driver-bus') == 'servo_bus-bus'
    seen = {}

    def named():
        seen['ok'] = name_os_thread()
        seen['comm'] = comm(threading.get_native_id())

    th = threading.Thread(target=named, name='a-name-longer-than-the-kernel-keeps')
    th.start()
    th.join()
    assert seen == {'ok': True, 'comm': 'a-name-longer-t'}   # 15 bytes
