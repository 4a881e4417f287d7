"""The virtual controller and the pyserial backend (over loop:// and real pseudo-terminals)."""

from __future__ import annotations

import numpy as np
import pytest
import serial

from app.planning.gait import plan
from app.servo.backends import BackendError, SerialBackend, SimBackend, list_ports
from app.servo.calibration import default_lx16a_servo_map, default_servo_map, validate_plan
from app.servo.protocols import PROTOCOLS, get_protocol
from tests.support.servo_emulator import PtyEmulator


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def _map_for(protocol: str):
    return default_lx16a_servo_map() if protocol == "lx16a" else default_servo_map()


@pytest.mark.parametrize("protocol", sorted(PROTOCOLS))
def test_sim_decodes_frames_into_the_planned_pose(protocol):
    servo_map = _map_for(protocol)
    frames = validate_plan(plan(), servo_map)
    sim = SimBackend(servo_map, protocol)
    sim.open()
    assert sim.pose().relaxed.all()  # never commanded: limp
    encoder = get_protocol(protocol)
    for k in range(3):
        sim.write(encoder.encode_frame(servo_map.channels, frames.pulses_us[k], 0.0))
    pose = sim.pose()
    assert pose.frames == 3 and pose.decode_errors == 0
    assert not pose.relaxed.any()
    tolerance = encoder.resolution_us / 2 / 400  # half a step, in rad
    assert np.allclose(pose.angles_rad, frames.angles_rad[2], atol=tolerance)
    sim.write(encoder.encode_relax(servo_map.channels))
    assert sim.pose().relaxed.all()


def test_sim_interpolates_over_the_move_time_like_the_controller():
    clock = FakeClock()
    servo_map = default_servo_map()
    sim = SimBackend(servo_map, "ssc32", clock=clock)
    sim.open()
    ssc32 = get_protocol("ssc32")
    sim.write(ssc32.encode_frame(servo_map.channels, [1500] * 12, 0.1))
    sim.write(ssc32.encode_frame(servo_map.channels, [1700] * 12, 0.1))
    clock.now += 0.05
    halfway = sim.pose()
    assert np.allclose(halfway.pulses_us, 1600)
    assert np.allclose(halfway.target_angles_rad, 200 / servo_map.gain_us_per_rad[0])
    clock.now += 0.06
    assert np.allclose(sim.pose().pulses_us, 1700)


def test_sim_unplug_and_replug():
    sim = SimBackend(default_servo_map())
    with pytest.raises(serial.PortNotOpenError):
        sim.write(b"#0P1500\r")
    sim.open()
    sim.unplug()
    with pytest.raises(serial.SerialException, match="unplugged"):
        sim.write(b"#0P1500\r")
    sim.open()
    sim.write(b"#0P1500\r")
    assert sim.pose().bytes_received == 8


def test_serial_backend_over_pyserial_loop_url():
    backend = SerialBackend("loop://", 115200)
    backend.open()
    frame = get_protocol("maestro").encode_frame(range(12), [1500.0] * 12, 0.02)
    backend.write(frame)
    assert backend._serial.read(len(frame)) == frame
    backend.close()
    backend.close()  # twice is fine
    assert not backend.is_open
    with pytest.raises(serial.PortNotOpenError):
        backend.write(frame)


def test_serial_backend_over_a_pty_and_exclusive_open():
    with PtyEmulator("ssc32", range(12)) as emulator:
        first = SerialBackend(emulator.path, exclusive=True)
        first.open()
        second = SerialBackend(emulator.path, exclusive=True)
        with pytest.raises(BackendError, match="cannot open") as info:
            second.open()
        assert emulator.path in str(info.value) and "\n" not in str(info.value)
        first.write(get_protocol("ssc32").encode_frame(range(12), [1500] * 12, 0.02))
        assert emulator.wait_frames(1)
        assert emulator.frames[0].pulses_us == dict.fromkeys(range(12), 1500.0)
        first.close()


def test_serial_backend_errors_are_one_line():
    with pytest.raises(BackendError, match="/dev/trotter-no-such-port: cannot open"):
        SerialBackend("/dev/trotter-no-such-port").open()
    with pytest.raises(BackendError, match="no serial port"):
        SerialBackend("")
    with pytest.raises(BackendError, match="cannot open"):
        SerialBackend("bogus://x").open()


def test_list_ports_reports_what_pyserial_sees():
    devices = [port.device for port in list_ports()]
    assert devices == sorted(devices)
    assert all(isinstance(d, str) and d for d in devices)
