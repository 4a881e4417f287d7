"""The pca9685 backend against a register-level PCA9685 emulator behind smbus2's interface:
set-up by the datasheet, frames, timing, stop and relax, a lost bus, refusals, and the API.

Timing bounds are functional, as in tests/unit/servo/test_streamer.py; speed is in tests/bench/.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from fastapi.testclient import TestClient
from smbus2 import i2c_msg

from app.api import ApiSettings, create_app
from app.planning.gait import plan
from app.runtime.session import Session
from app.servo.backends import BackendError, SimBackend
from app.servo.calibration import (
    JOINT_NAMES,
    PlanRefusedError,
    PulseFrames,
    default_servo_map,
    validate_plan,
)
from app.servo.controller import LinkChoice, ServoController
from app.servo.pca9685 import (
    ALL_LED_OFF_H,
    FULL_BIT,
    LED0_ON_L,
    MODE1,
    MODE1_AI,
    MODE1_RESTART,
    MODE1_SLEEP,
    MODE2,
    MODE2_OCH,
    PRE_SCALE,
    Pca9685,
    Pca9685Decoder,
    split_messages,
)
from app.servo.pca9685_backend import Pca9685Backend, Pca9685Settings
from app.servo.pca9685_counts import step_us
from app.servo.streamer import Streamer, StreamState
from tests.support.pca9685_emulator import Pca9685Emulator

INTERVAL_S = 0.02
STOP_MARGIN_S = 0.05  # scheduling slack on a busy machine, on top of one interval
CHANNELS_12 = tuple(range(12))


def _frames(interval_s: float = INTERVAL_S, servo_map=None) -> PulseFrames:
    servo_map = servo_map or default_servo_map()
    planned = validate_plan(plan(), servo_map)
    return PulseFrames(planned.pulses_us, interval_s, servo_map)


def _connected(emulator: Pca9685Emulator, frequency_hz: float = 50.0) -> Pca9685Backend:
    backend = Pca9685Backend(1, emulator.address, frequency_hz, bus_factory=emulator.factory)
    backend.open()
    return backend


# --- the emulator follows the datasheet ---------------------------------------------------------


def test_the_emulator_powers_up_asleep_with_every_output_off():
    chip = Pca9685Emulator()
    assert chip.read_byte_data(0x40, MODE1) == 0x11  # SLEEP, ALLCALL
    assert chip.read_byte_data(0x40, MODE2) == 0x04  # OUTDRV
    assert chip.read_byte_data(0x40, PRE_SCALE) == 0x1E  # 200 Hz
    assert chip.outputs_us == (None,) * 16


def test_prescale_is_written_only_asleep():
    chip = Pca9685Emulator()
    chip.write_byte_data(0x40, PRE_SCALE, 121)
    assert chip.prescale == 121
    chip.write_byte_data(0x40, MODE1, 0x00)  # wake
    chip.write_byte_data(0x40, PRE_SCALE, 101)
    assert chip.prescale == 121 and chip.errors == ["PRE_SCALE written while awake: ignored"]
    chip.write_byte_data(0x40, MODE1, MODE1_SLEEP)
    chip.write_byte_data(0x40, PRE_SCALE, 1)
    assert chip.prescale == 3  # the hardware forces at least 3


def test_auto_increment_and_its_rollovers():
    chip = Pca9685Emulator()
    # Without AI every byte lands in the one register addressed.
    chip.i2c_rdwr(i2c_msg.write(0x40, [LED0_ON_L, 1, 2, 3]))
    assert chip.registers[LED0_ON_L : LED0_ON_L + 3] == bytes((3, 0, 0))
    chip.write_byte_data(0x40, MODE1, MODE1_AI | MODE1_SLEEP)
    chip.i2c_rdwr(i2c_msg.write(0x40, [LED0_ON_L, 1, 2, 3, 4]))
    assert chip.registers[LED0_ON_L : LED0_ON_L + 4] == bytes((1, 2, 3, 4))
    # Past LED15_OFF_H (0x45) the pointer rolls over to MODE1.
    chip.i2c_rdwr(i2c_msg.write(0x40, [0x45, 0x00, MODE1_AI]))
    assert chip.registers[0x45] == 0 and chip.registers[MODE1] == MODE1_AI  # awake now
    # From 0xFA to PRE_SCALE (0xFE), then to MODE1.
    chip.write_byte_data(0x40, MODE1, MODE1_AI | MODE1_SLEEP)
    chip.i2c_rdwr(i2c_msg.write(0x40, [0xFA, 0, 0, 0, FULL_BIT, 121, MODE1_AI | MODE1_SLEEP]))
    assert chip.prescale == 121 and chip.outputs_us == (None,) * 16
    # The ALL_LED registers read 0; reserved registers are not acknowledged.
    assert chip.read_byte_data(0x40, ALL_LED_OFF_H) == 0
    with pytest.raises(OSError, match="reserved"):
        chip.write_byte_data(0x40, 0x50, 1)


def test_reads_through_smbus2_messages_and_only_its_address_answers():
    chip = Pca9685Emulator(address=0x41)
    read = i2c_msg.read(0x41, 2)
    chip.i2c_rdwr(i2c_msg.write(0x41, [MODE1]), read)
    assert list(read) == [0x11, 0x11]  # without AI the pointer stays on MODE1
    chip.write_byte_data(0x41, MODE1, 0x11 | MODE1_AI)
    read = i2c_msg.read(0x41, 2)
    chip.i2c_rdwr(i2c_msg.write(0x41, [MODE1]), read)
    assert list(read) == [0x31, 0x04]  # MODE1, then MODE2
    with pytest.raises(OSError):
        chip.read_byte_data(0x40, MODE1)
    chip.write_byte_data(0x70, MODE2, 0x04)  # the All Call address takes writes


def test_full_off_wins_over_full_on_and_on_off_wrap():
    chip = Pca9685Emulator()
    chip.write_byte_data(0x40, MODE1, MODE1_AI)
    assert chip.outputs_us == (None,) * 16
    chip.write_byte_data(0x40, LED0_ON_L + 3, 0)  # at once: before the oscillator settled
    assert chip.errors == [
        "an output was set before the oscillator settled (500 µs)",
        "channel 0: ON = OFF = 0",  # the datasheet forbids equal counts
    ]
    chip.i2c_rdwr(i2c_msg.write(0x40, [LED0_ON_L, 0, 0, 0x33, 0x01]))  # 0 to 307
    chip.i2c_rdwr(i2c_msg.write(0x40, [LED0_ON_L + 4, 0x00, 0x0F, 0x64, 0x00]))  # 3840 to 100
    chip.i2c_rdwr(i2c_msg.write(0x40, [LED0_ON_L + 8, 0, FULL_BIT, 0, FULL_BIT]))
    chip.i2c_rdwr(i2c_msg.write(0x40, [LED0_ON_L + 12, 0, FULL_BIT, 0, 0]))
    step = chip.step_us
    widths = chip.outputs_us
    assert widths[0] == pytest.approx(307 * step)
    assert widths[1] == pytest.approx((4096 - 3840 + 100) * step)
    assert widths[2] is None  # full off wins
    assert widths[3] == pytest.approx(4096 * step)  # full on


def test_outputs_change_at_the_stop_unless_och_is_set():
    chip = Pca9685Emulator()
    chip.write_byte_data(0x40, MODE1, MODE1_AI)
    frame = [LED0_ON_L] + [0, 0, 0x33, 0x01] * 12
    chip.i2c_rdwr(i2c_msg.write(0x40, frame))
    assert chip.glitches == 0
    chip.write_byte_data(0x40, MODE2, 0x04 | MODE2_OCH)
    chip.i2c_rdwr(i2c_msg.write(0x40, [LED0_ON_L] + [0, 0, 0x00, 0x01] * 12))
    assert chip.glitches > 0  # each ACK changed an output mid-frame


def test_restart_is_set_by_sleeping_while_running_and_needs_the_oscillator():
    chip = Pca9685Emulator()
    chip.write_byte_data(0x40, MODE1, MODE1_AI)
    time.sleep(0.001)  # the oscillator's 500 µs
    chip.i2c_rdwr(i2c_msg.write(0x40, [LED0_ON_L, 0, 0, 0x33, 0x01]))
    assert chip.errors == []
    chip.write_byte_data(0x40, MODE1, MODE1_AI | MODE1_SLEEP)
    assert chip.registers[MODE1] & MODE1_RESTART
    chip.write_byte_data(0x40, MODE1, MODE1_AI)
    chip.write_byte_data(0x40, MODE1, MODE1_AI | MODE1_RESTART)  # at once: too soon
    assert chip.errors == ["RESTART written less than 500 µs after waking"]
    assert not chip.registers[MODE1] & MODE1_RESTART


# --- set-up ------------------------------------------------------------------------------------


@pytest.mark.parametrize(("frequency_hz", "prescale"), [(50.0, 121), (60.0, 101)])
def test_open_sets_the_chip_up_as_the_datasheet_asks(frequency_hz, prescale):
    chip = Pca9685Emulator()
    backend = _connected(chip, frequency_hz)
    assert chip.opened_bus == 1
    assert chip.prescale == prescale and chip.errors == []
    mode1 = chip.registers[MODE1]
    assert not mode1 & MODE1_SLEEP and mode1 & MODE1_AI and not mode1 & MODE1_RESTART
    assert chip.registers[MODE2] == 0x04  # OUTDRV, OCH = 0: outputs change at the STOP
    assert chip.outputs_us == (None,) * 16  # nothing moves until the first frame
    assert "0x40 on I2C bus 1 at" in backend.description
    backend.close()
    assert chip.closed and not backend.is_open


def test_a_chip_left_running_is_restarted_after_the_oscillator_settles():
    chip = Pca9685Emulator()
    chip.write_byte_data(0x40, MODE1, MODE1_AI)
    chip.i2c_rdwr(i2c_msg.write(0x40, [LED0_ON_L, 0, 0, 0x33, 0x01]))
    chip.errors.clear()  # this test wrote before the oscillator settled; the backend must not
    _connected(chip).close()
    assert chip.errors == [] and not chip.registers[MODE1] & MODE1_RESTART
    assert chip.outputs_us == (None,) * 16


def test_no_chip_at_the_address_is_one_line():
    chip = Pca9685Emulator(address=0x41)
    backend = Pca9685Backend(1, 0x40, bus_factory=chip.factory)
    with pytest.raises(BackendError) as caught:
        backend.open()
    assert str(caught.value).startswith("no PCA9685 answers at 0x40 on I2C bus 1")
    assert "\n" not in str(caught.value) and chip.closed and not backend.is_open


def test_a_missing_bus_and_a_denied_one_say_what_to_do():
    def missing(bus):
        raise FileNotFoundError(2, "No such file or directory", f"/dev/i2c-{bus}")

    def denied(bus):
        raise PermissionError(13, "Permission denied", f"/dev/i2c-{bus}")

    with pytest.raises(BackendError, match="/dev/i2c-3 does not exist: enable I2C"):
        Pca9685Backend(3, bus_factory=missing).open()
    with pytest.raises(BackendError, match="add yourself to the i2c group"):
        Pca9685Backend(1, bus_factory=denied).open()


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"address": 0x20}, "not a PCA9685's"),
        ({"address": 0x70}, "All Call"),
        ({"frequency_hz": 2000.0}, "outside what a PCA9685 runs"),
        ({"frequency_hz": 0.0}, "must be a positive number"),
        ({"bus": -1}, "I2C bus -1"),
    ],
)
def test_bad_settings_are_refused_in_one_line(settings, message):
    with pytest.raises(BackendError, match=message) as caught:
        Pca9685Backend(**settings)
    assert "\n" not in str(caught.value)


def test_output_enable_without_gpiod_is_refused_in_one_line():
    try:  # gpiod is not a dependency: its absence is the case here
        import gpiod  # noqa: F401
    except ImportError:
        pass
    else:
        pytest.skip("gpiod is installed here")
    chip = Pca9685Emulator()
    backend = Pca9685Backend(1, oe_gpio=17, bus_factory=chip.factory)
    with pytest.raises(BackendError, match="GPIO 17 needs the gpiod library") as caught:
        backend.open()
    assert "\n" not in str(caught.value) and not backend.is_open


# --- frames ------------------------------------------------------------------------------------


def test_a_frame_is_one_transaction_of_one_auto_increment_write():
    protocol = Pca9685(50.0)
    data = protocol.encode_frame(CHANNELS_12, [1500.0] * 12, 0.02)
    (message,) = split_messages(data)
    assert message[0] == LED0_ON_L and len(message) == 1 + 4 * 12
    # 1500 µs = 307 steps of 4.88 µs: ON 0, OFF 307 = 0x133.
    assert message[1:5] == bytes((0, 0, 0x33, 0x01))
    # Channels with a gap: one message per run, still one transaction.
    gapped = split_messages(protocol.encode_frame((0, 1, 4, 5), [1500.0] * 4, 0.02))
    assert [m[0] for m in gapped] == [LED0_ON_L, LED0_ON_L + 16]
    assert split_messages(protocol.encode_relax(CHANNELS_12)) == [bytes((ALL_LED_OFF_H, FULL_BIT))]


def test_the_sim_backend_plays_pca9685_frames():
    servo_map = default_servo_map()
    protocol = Pca9685(60.0)
    sim = SimBackend(servo_map, protocol)
    sim.open()
    frames = _frames()
    sim.write(protocol.encode_frame(servo_map.channels, frames.pulses_us[3], 0.02))
    pose = sim.pose()
    assert pose.decode_errors == 0 and not pose.relaxed.any()
    assert np.abs(pose.pulses_us - frames.pulses_us[3]).max() <= step_us(60.0) / 2
    sim.write(protocol.encode_relax(servo_map.channels))
    assert sim.pose().relaxed.all()
    assert isinstance(protocol.decoder(), Pca9685Decoder)


def test_every_frame_reaches_the_chip_within_one_step_and_on_time():
    frames = _frames()
    cycles = 2
    chip = Pca9685Emulator()
    backend = _connected(chip)
    streamer = Streamer(backend, backend.protocol, realtime=True)  # as the CLI and designer
    streamer.start(frames, cycles)
    status = streamer.wait(10)
    assert status.state is StreamState.DONE
    assert status.frames_sent == cycles * frames.frames
    backend.close()
    received = chip.frames(frames.channels)
    assert chip.errors == [] and chip.glitches == 0
    assert len(received) == cycles * frames.frames
    step = step_us(50.0)
    for k, transaction in enumerate(received):
        got = np.array([transaction.widths_us[c] for c in frames.channels])
        assert np.all(np.abs(got - frames.pulses_us[k % frames.frames]) <= step / 2 + 1e-9)
        assert all(transaction.widths_us[c] is None for c in range(12, 16))  # untouched: off
    times = np.array([t.time_s for t in received])
    assert status.stats is not None
    if status.stats.reanchors == 0:
        assert (times[-1] - times[0]) / (len(times) - 1) == pytest.approx(INTERVAL_S, rel=0.1)
    span, scheduled = times[-1] - times[0], (len(received) - 1) * INTERVAL_S
    assert span > scheduled - 2 * INTERVAL_S
    assert span == pytest.approx(scheduled + status.stats.drift_s, abs=2 * INTERVAL_S)


@pytest.mark.parametrize("relax", [False, True])
def test_stop_and_relax_turn_every_channel_full_off_within_one_interval(relax):
    interval = 0.05
    frames = _frames(interval)
    chip = Pca9685Emulator()
    backend = _connected(chip)
    streamer = Streamer(backend, backend.protocol, realtime=True)
    streamer.start(frames, cycles=None)
    assert chip.wait_for(lambda c: len(c.frames(frames.channels)) >= 4)
    time.sleep(interval / 2)
    pressed = time.monotonic()
    button = threading.Thread(target=lambda: streamer.stop(relax=relax))
    button.start()
    button.join(5)
    assert chip.wait_for(lambda c: c.outputs_us == (None,) * 16, 2)
    released = next(t for t in reversed(chip.log) if ALL_LED_OFF_H in t.registers)
    status = streamer.status()
    sent = len(chip.frames(frames.channels))
    time.sleep(3 * interval)  # nothing more may arrive
    assert len(chip.frames(frames.channels)) == sent == status.frames_sent
    assert status.state is StreamState.STOPPED and status.relaxed
    assert released.registers == (ALL_LED_OFF_H,) and released.widths_us == (None,) * 16
    assert released.time_s - pressed < interval + STOP_MARGIN_S
    assert chip.outputs_us == (None,) * 16
    backend.close()


def test_losing_the_bus_mid_stream_stops_it_with_one_error_line():
    frames = _frames()
    chip = Pca9685Emulator()
    backend = _connected(chip)
    chip.fail_from = chip.transactions + 6  # the sixth frame fails
    streamer = Streamer(backend, backend.protocol)
    streamer.start(frames, cycles=None)
    status = streamer.wait(5)
    assert status.state is StreamState.ERROR and status.frames_sent == 5
    assert (
        status.error
        == "device error after 5 frames: [Errno 121] Remote I/O error (the bus is gone)"
    )
    assert "\n" not in status.error
    assert not backend.is_open and chip.closed


def test_a_pulse_that_quantises_outside_the_calibration_sends_nothing():
    step = step_us(50.0)
    max_us = 400 * step - step / 4  # a pulse at this max rounds up to 400 steps, past it
    servo_map = default_servo_map().with_joint("LF_knee", max_us=max_us)
    pulses = np.full((6, 12), 1500.0)
    pulses[3, JOINT_NAMES.index("LF_knee")] = max_us  # inside the calibration as planned
    table = PulseFrames(pulses, INTERVAL_S, servo_map)
    chip = Pca9685Emulator()
    backend = _connected(chip)
    streamer = Streamer(backend, backend.protocol)
    before = len(chip.log)
    with pytest.raises(PlanRefusedError) as caught:
        streamer.start(table, 1)
    assert (caught.value.joint, caught.value.frame) == ("LF_knee", 3)
    assert str(caught.value).startswith("refused before sending: frame 3, joint LF_knee: pulse")
    assert f"quantises to {400 * step:.1f} µs" in str(caught.value)
    assert len(chip.log) == before and not streamer.is_streaming  # not one byte
    backend.close()


# --- the controller and the API ----------------------------------------------------------------


def test_the_controller_connects_a_pca9685_with_its_settings():
    chip = Pca9685Emulator(address=0x41)
    controller = ServoController(i2c_bus_factory=chip.factory)
    info = controller.connect("pca9685", pca9685=Pca9685Settings(2, 0x41, 60.0))
    assert info.connected and info.kind == "pca9685" and chip.opened_bus == 2
    assert info.step_us == pytest.approx(step_us(60.0)) and chip.prescale == 101
    controller.neutral(0.1)
    assert chip.outputs_us[0] == pytest.approx(368 * 4.08)  # 1500 µs: 367.6 steps of 4.08 µs
    # Reconnecting the same chip closes the first link before opening again.
    controller.connect("pca9685", pca9685=Pca9685Settings(2, 0x41, 50.0))
    assert controller.connected and chip.prescale == 121 and not chip.closed
    controller.relax()
    assert chip.outputs_us == (None,) * 16
    controller.disconnect()
    assert chip.closed


@pytest.fixture
def chip():
    return Pca9685Emulator()


@pytest.fixture
def client(chip):
    session = Session(servo=ServoController(i2c_bus_factory=chip.factory))
    with TestClient(create_app(session, ApiSettings())) as client:
        yield client


def test_api_connects_the_pca9685_and_plays_a_cycle(client, chip):
    reply = client.post(
        "/api/servo-link/connect",
        json={"backend": "pca9685", "i2c_bus": 1, "i2c_address": 0x40, "pwm_frequency_hz": 50},
    )
    assert reply.status_code == 200, reply.text
    body = reply.json()
    assert body["backend"] == "pca9685" and body["connected"]
    assert body["pca9685"] == {"bus": 1, "address": 64, "frequency_hz": 50.0, "oe_gpio": None}
    assert body["pwm_step_us"] == pytest.approx(4.88)
    assert client.post("/api/servo-link/upload", json={"cycles": 1}).status_code == 200
    assert chip.wait_for(lambda c: len(c.frames(CHANNELS_12)) >= 10)
    client.post("/api/servo-link/stop", json={})
    assert chip.wait_for(lambda c: c.outputs_us == (None,) * 16, 2)  # the stop released all


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"i2c_address": 0x20}, "i2c_address"),
        ({"i2c_address": 0x70}, "i2c_address"),
        ({"pwm_frequency_hz": 5000}, "pwm_frequency_hz"),
        ({"pwm_frequency_hz": 0}, "pwm_frequency_hz"),
        ({"i2c_bus": -1}, "i2c_bus"),
        ({"oe_gpio": -3}, "oe_gpio"),
    ],
)
def test_api_refuses_bad_pca9685_settings_with_one_line_422(client, chip, body, field):
    reply = client.post("/api/servo-link/connect", json={"backend": "pca9685", **body})
    assert reply.status_code == 422, reply.text
    (error,) = reply.json()["errors"]
    assert field in ".".join(map(str, error["loc"])) and "\n" not in error["msg"]
    detail = reply.json()["detail"]
    assert field in detail and "\n" not in detail
    assert chip.opened_bus is None


# --- the Robot and Calibration panels ------------------------------------------------------------


def test_the_robot_panel_offers_the_preselected_pca9685_and_shows_its_step():
    from tests.support.browser_helpers import running_designer

    chip = Pca9685Emulator(address=0x41)
    session = Session(servo=ServoController(i2c_bus_factory=chip.factory))
    session.servo.link_choice = LinkChoice("pca9685", pca9685=Pca9685Settings(1, 0x41, 60.0))
    with running_designer(session) as designer:
        panel = designer.servo_link_panel
        assert panel.robot.backend.value == "pca9685"
        assert panel.robot.i2c_address.value == "0x41" and panel.robot.pwm_frequency.value == 60
        assert panel.calibration.step.content == ""  # the sim has no step to show
        assert session.servo.connection().kind == "sim"  # preselected, not connected
        panel.robot.i2c_address.value = "0x20"
        assert panel.connect() is False
        assert "not a PCA9685's" in panel.robot.notice.content
        assert "\n" not in panel.robot.notice.content
        panel.robot.i2c_address.value = "41"  # hex, with or without 0x
        assert panel.connect() is True, panel.robot.notice.content
        assert session.servo.connection().kind == "pca9685" and chip.prescale == 101
        panel.refresh_status()
        assert "PCA9685 step: **4.08 µs**" in panel.calibration.step.content


# --- the command line ---------------------------------------------------------------------------

FAST_FLAGS = ["--stride", "0.06", "--period", "0.5", "--keyframes", "10"]  # 50 ms keyframes


@pytest.fixture
def chip_on_smbus(monkeypatch):
    """The emulator as the bus ``smbus2.SMBus(n)`` opens: the CLI's own path to the chip."""
    import smbus2

    chip = Pca9685Emulator()
    monkeypatch.setattr(smbus2, "SMBus", chip.factory)
    return chip


def test_upload_plays_one_cycle_on_the_pca9685(chip_on_smbus, capsys):
    from app.cli import main

    code = main(["upload", "--backend", "pca9685", "--pwm-frequency", "60", *FAST_FLAGS])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "sent 10 frames of 10" in out and "PCA9685 0x40 on I2C bus 1 at 59.84 Hz" in out
    assert len(chip_on_smbus.frames(CHANNELS_12)) == 10 and chip_on_smbus.prescale == 101
    assert chip_on_smbus.errors == []


def test_upload_losing_the_bus_is_one_error_line(chip_on_smbus, capsys):
    from app.cli import main

    chip_on_smbus.fail_from = 12  # set-up takes 7 transactions: the fifth frame fails
    code = main(["upload", "--backend", "pca9685", "--cycles", "0", *FAST_FLAGS])
    err = capsys.readouterr().err
    assert code == 1
    lines = [line for line in err.splitlines() if "error" in line]
    assert lines == [
        "trotter upload: error: device error after 4 frames: [Errno 121] Remote I/O error "
        "(the bus is gone)"
    ]


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--i2c-address", "0x20"], "not a PCA9685's"),
        (["--i2c-address", "forty"], "is not an address"),
        (["--pwm-frequency", "5000"], "outside what a PCA9685 runs"),
        (["--pwm-frequency", "fast"], "is not a number"),
        (["--i2c-bus", "-1"], "must be 0 or more"),
    ],
)
def test_bad_pca9685_flags_exit_2_in_one_line(flags, message, capsys):
    from app.cli import main

    with pytest.raises(SystemExit) as caught:
        main(["upload", "--backend", "pca9685", *flags])
    assert caught.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert message in err[-1]


def test_no_i2c_bus_here_is_one_line_and_exit_2(capsys):
    from app.cli import main

    code = main(["upload", "--backend", "pca9685", "--i2c-bus", "250", *FAST_FLAGS])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and "/dev/i2c-250 does not exist: enable I2C" in err[0]


def test_serve_flags_preselect_the_link():
    import argparse

    from app.cli.serve import add_arguments, link_choice_from_args

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args(
        ["--backend", "pca9685", "--i2c-bus", "1", "--i2c-address", "0x41", "--pwm-frequency", "60"]
    )
    assert link_choice_from_args(args) == LinkChoice(
        "pca9685", None, 115200, Pca9685Settings(1, 0x41, 60.0, None)
    )
