"""Encoders against the vendors' documented bytes; decoders against the encoders."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.servo.protocols import (
    LX16A_BROADCAST_ID,
    PROTOCOLS,
    Lx16aDecoder,
    MaestroDecoder,
    ProtocolError,
    Relax,
    Ssc32Decoder,
    Targets,
    get_protocol,
    lx16a_checksum,
    lx16a_frame,
    lx16a_move_start,
    lx16a_move_time_write,
    lx16a_packet,
    lx16a_position_from_pulse,
    lx16a_pulse_from_position,
    lx16a_unload,
    maestro_set_multiple_targets,
    maestro_set_target,
    maestro_targets,
    ssc32_group_move,
    ssc32_relax,
    wire_time_s,
)

CHANNELS_12 = tuple(range(12))


# --- SSC-32 ---------------------------------------------------------------------------------


def test_ssc32_group_move_matches_the_manuals_example():
    # SSC-32U user guide, "Multiple servo command", example 1: #5 P1600 #10 P750 T2500 <cr>
    assert ssc32_group_move([5, 10], [1600, 750], 2500) == b"#5P1600#10P750T2500\r"


def test_ssc32_decoder_reads_the_manuals_spelling_with_spaces_and_speed():
    decoder = Ssc32Decoder()
    commands = decoder.feed(b"#5 P1600 #10 P750 T2500 \r#5 p1600 #17 P750 S500 #2 P2250 t2000\r")
    assert commands == [
        Targets({5: 1600.0, 10: 750.0}, 2500),
        Targets({5: 1600.0, 17: 750.0, 2: 2250.0}, 2000),
    ]
    assert decoder.errors == []


def test_ssc32_relax_is_p0_per_channel():
    assert ssc32_relax([5]) == b"#5P0\r"
    decoder = Ssc32Decoder()
    assert decoder.feed(ssc32_relax(CHANNELS_12)) == [Relax(CHANNELS_12)]


def test_ssc32_refuses_what_the_board_would_clamp():
    with pytest.raises(ProtocolError, match="channel 3 pulse 2501") as info:
        ssc32_group_move([3], [2501], 20)
    assert info.value.channel == 3
    with pytest.raises(ProtocolError, match="channel 32"):
        ssc32_group_move([32], [1500], 20)


def test_ssc32_frame_for_twelve_servos_and_its_wire_time():
    frame = get_protocol("ssc32").encode_frame(CHANNELS_12, [1500] * 12, 0.05)
    assert frame.startswith(b"#0P1500#1P1500") and frame.endswith(b"#11P1500T50\r")
    assert len(frame) == 10 * 7 + 2 * 8 + 3 + 1
    assert wire_time_s(len(frame), 115200) == pytest.approx(90 * 10 / 115200)


def test_ssc32_decoder_reports_a_line_it_cannot_parse():
    decoder = Ssc32Decoder()
    assert decoder.feed(b"#5P\rQ\r") == []
    assert len(decoder.errors) == 2


# --- Maestro --------------------------------------------------------------------------------


def test_maestro_set_target_matches_the_users_guide():
    # Maestro user's guide 5.e: channel 2 to 1500 µs (6000 quarter-µs) = 0x84, 0x02, 0x70, 0x2E;
    # and 5.c: channel 0 to 1500 µs = 0x84, 0x00, 0x70, 0x2E.
    assert maestro_set_target(2, 1500) == bytes([0x84, 0x02, 0x70, 0x2E])
    assert maestro_set_target(0, 1500) == bytes([0x84, 0x00, 0x70, 0x2E])


def test_maestro_set_multiple_targets_matches_the_users_guide():
    # "to set channel 3 to 0 (off) and channel 4 to 6000 (neutral)": 9F 02 03 00 00 70 2E
    expected = bytes([0x9F, 0x02, 0x03, 0x00, 0x00, 0x70, 0x2E])
    assert maestro_set_multiple_targets(3, [0, 1500]) == expected
    assert MaestroDecoder().feed(expected) == [Targets({4: 1500.0}), Relax((3,))]


def test_maestro_decoder_reads_the_pololu_protocol_form():
    # The guide's Pololu-protocol example: device 12, channel 0 to 1500 µs.
    decoder = MaestroDecoder()
    assert decoder.feed(bytes([0xAA, 0x0C, 0x04, 0x00, 0x70, 0x2E])) == [Targets({0: 1500.0})]
    assert decoder.errors == []


def test_maestro_frame_is_one_set_multiple_targets_per_run_of_channels():
    frame = maestro_targets(CHANNELS_12, [1500.0] * 12)
    assert frame[:3] == bytes([0x9F, 12, 0]) and len(frame) == 3 + 24
    split = maestro_targets([0, 1, 2, 7, 8, 20], [1500.0] * 6)
    assert split[:3] == bytes([0x9F, 3, 0])
    assert split[9:12] == bytes([0x9F, 2, 7])
    assert split[16:] == maestro_set_target(20, 1500.0)
    assert len(maestro_targets(CHANNELS_12, [1500.0] * 12, multiple=False)) == 48


def test_maestro_quarter_microseconds_and_relax():
    assert maestro_set_target(1, 1500.25)[2:] == bytes([6001 & 0x7F, 6001 >> 7])
    relax = get_protocol("maestro").encode_relax(CHANNELS_12)
    assert MaestroDecoder().feed(relax) == [Relax(CHANNELS_12)]
    with pytest.raises(ProtocolError):
        maestro_set_target(24, 1500)


def test_maestro_decoder_resyncs_after_a_cut_short_command():
    decoder = MaestroDecoder()
    assert decoder.feed(bytes([0x84, 0x02]) + maestro_set_target(1, 1000)) == [Targets({1: 1000.0})]
    assert decoder.errors == ["Maestro: command 0x84 cut short"]


# --- LX-16A ---------------------------------------------------------------------------------


def test_lx16a_move_time_write_matches_the_documented_packet():
    # Servo 1 to position 500 over 1000 ms: 55 55 01 07 01 F4 01 E8 03 16
    assert lx16a_move_time_write(1, 500, 1000) == bytes.fromhex("55 55 01 07 01 F4 01 E8 03 16")


def test_lx16a_checksum_of_a_captured_read_packet():
    # SERVO_VIN_READ (27) to servo 1, as captured on a bus: 55 55 01 03 1B E0
    assert lx16a_packet(1, 27) == bytes.fromhex("55 55 01 03 1B E0")
    assert lx16a_checksum(bytes.fromhex("01 03 1B")) == 0xE0


def test_lx16a_frame_stores_twelve_moves_then_starts_them_together():
    pulses = [1000.0 + 100 * k for k in range(12)]
    ids = tuple(range(1, 13))
    frame = lx16a_frame(ids, pulses, 20)
    assert len(frame) == 12 * 10 + 6
    assert frame.endswith(lx16a_move_start())
    assert lx16a_move_start() == lx16a_packet(LX16A_BROADCAST_ID, 11)
    decoder = Lx16aDecoder()
    # Nothing moves before the broadcast start arrives.
    assert decoder.feed(frame[:-6]) == []
    assert decoder.feed(frame[-6:]) == [Targets(dict(zip(ids, pulses, strict=True)), 20)]
    assert decoder.errors == []


def test_lx16a_positions_span_500_to_2500_microseconds():
    assert lx16a_position_from_pulse(1500, 1) == 500
    assert lx16a_position_from_pulse(500, 1) == 0
    assert lx16a_position_from_pulse(2500, 1) == 1000
    assert lx16a_pulse_from_position(250) == 1000.0
    with pytest.raises(ProtocolError, match="servo 4 pulse 2502") as info:
        lx16a_position_from_pulse(2502, 4)
    assert info.value.channel == 4


def test_lx16a_unload_and_a_corrupt_packet():
    decoder = Lx16aDecoder()
    assert decoder.feed(lx16a_unload(7)) == [Relax((7,))]
    corrupt = bytearray(lx16a_move_time_write(1, 500, 1000))
    corrupt[5] ^= 0x01
    assert decoder.feed(bytes(corrupt)) == []
    assert "bad checksum" in decoder.errors[0]
    assert decoder.feed(lx16a_move_time_write(1, 500, 1000)) == [Targets({1: 1500.0}, 1000)]


# --- every protocol: encode then decode ----------------------------------------------------


def test_the_registry():
    assert set(PROTOCOLS) == {"ssc32", "maestro", "lx16a"}
    with pytest.raises(ProtocolError, match="unknown protocol"):
        get_protocol("dynamixel")


def _quantised(protocol_name: str, pulses: list[float]) -> list[float]:
    step = get_protocol(protocol_name).resolution_us
    return [500.0 + step * round((p - 500.0) / step) for p in pulses]


@settings(max_examples=60, deadline=None)
@given(
    name=st.sampled_from(sorted(PROTOCOLS)),
    channels=st.lists(st.integers(1, 23), min_size=1, max_size=12, unique=True),
    data=st.data(),
)
def test_decoding_an_encoded_frame_gives_its_targets_back(name, channels, data):
    protocol = get_protocol(name)
    pulses = data.draw(
        st.lists(
            st.floats(500, 2500, allow_nan=False), min_size=len(channels), max_size=len(channels)
        )
    )
    move_s = data.draw(st.sampled_from([0.02, 0.05, 0.1]))
    frame = protocol.encode_frame(channels, pulses, move_s)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(frame)), max_size=4)))
    decoder = protocol.decoder()
    commands = []
    for start, end in zip([0, *cuts], [*cuts, len(frame)], strict=True):
        commands += decoder.feed(frame[start:end])
    assert decoder.errors == []
    decoded: dict[int, float] = {}
    for command in commands:
        assert isinstance(command, Targets)
        decoded.update(command.pulses_us)
        if name != "maestro":
            assert command.move_time_ms == round(move_s * 1000)
    expected = dict(zip(channels, _quantised(name, pulses), strict=True))
    assert decoded.keys() == expected.keys()
    for channel, pulse in expected.items():
        assert decoded[channel] == pytest.approx(pulse, abs=1e-9)
