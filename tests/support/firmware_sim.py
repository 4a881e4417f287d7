"""Build and run Trotter's Arduino firmware in simavr, with the PCA9685 model of
``firmware/sim/trotter_sim.c``, and read what the chip was told.

``tools()`` finds avr-gcc, avr-size, a C compiler and simavr's headers and libraries; a test
skips without them, except under CI (``CI`` set), where missing tools fail the test.
Everything built goes to a temporary folder, never into the repository.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
FIRMWARE = REPO / "firmware"
HARNESS_SOURCE = FIRMWARE / "sim" / "trotter_sim.c"
PROBE_SOURCE = FIRMWARE / "sim" / "twi_probe.c"
SIMAVR_HEADER = Path("/usr/include/simavr/sim_avr.h")
F_CPU_HZ = 16_000_000
AVR_CFLAGS = ["-DF_CPU=16000000UL", "-Os", "-Wall", "-Wextra", "-Werror"]
INSTALL_HINT = "apt-get install gcc-avr avr-libc simavr libsimavr-dev"
ARDUINO_AVR = Path("/usr/share/arduino/hardware/arduino/avr")
ARDUINO_VARIANTS = {"atmega328p": "standard", "atmega2560": "mega"}


def tools() -> None:
    """Skip (locally) or fail (CI) when the AVR toolchain or simavr is missing."""
    missing = [t for t in ("avr-gcc", "avr-size", "cc") if shutil.which(t) is None]
    if not SIMAVR_HEADER.exists():
        missing.append(str(SIMAVR_HEADER))
    if not missing:
        return
    message = f"missing {', '.join(missing)} ({INSTALL_HINT})"
    if os.environ.get("CI"):
        pytest.fail(f"CI needs the AVR toolchain and simavr: {message}")
    pytest.skip(f"firmware tests need the AVR toolchain and simavr: {message}")


def compile_as_the_ide(source: Path, mcu: str, out: Path) -> Build:
    """As the Arduino IDE compiles a sketch: Arduino.h included first, the IDE's C++ flags and
    the board's variant. The core library itself is not linked: Debian's arduino-core-avr
    1.8.7 does not build with its gcc-avr 5.4.0, and the sketch uses none of it."""
    tools()
    if not (ARDUINO_AVR / "cores" / "arduino" / "Arduino.h").exists():
        message = f"no Arduino core headers in {ARDUINO_AVR} (apt-get install arduino-core-avr)"
        if os.environ.get("CI"):
            pytest.fail(f"CI needs them: {message}")
        pytest.skip(message)
    flags = ["-DARDUINO=10807", "-DARDUINO_ARCH_AVR", "-std=gnu++11", "-fpermissive",
             "-fno-exceptions", "-fno-threadsafe-statics", "-flto", "-include", "Arduino.h",
             f"-I{ARDUINO_AVR / 'cores' / 'arduino'}",
             f"-I{ARDUINO_AVR / 'variants' / ARDUINO_VARIANTS[mcu]}"]  # fmt: skip
    return _avr_gcc(source, mcu, out, [*flags, "-x", "c++"])


def _avr_gcc(source: Path, mcu: str, out: Path, flags: list[str]) -> Build:
    subprocess.run(
        ["avr-gcc", f"-mmcu={mcu}", *AVR_CFLAGS, *flags, "-o", str(out), str(source)],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    size = subprocess.run(
        ["avr-size", str(out)], check=True, capture_output=True, text=True
    ).stdout.splitlines()[1]
    text, data, bss = (int(v) for v in size.split()[:3])
    return Build(out, text + data, data + bss)


def build_harness(build_dir: Path) -> Path:
    tools()
    build_dir.mkdir(parents=True, exist_ok=True)
    binary = build_dir / "trotter_sim"
    subprocess.run(
        ["cc", "-O2", "-Wall", "-Wextra", "-Werror", "-o", str(binary), str(HARNESS_SOURCE),
         "-lsimavr", "-lsimavrparts"],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    return binary


@dataclass(frozen=True)
class Build:
    elf: Path
    flash_bytes: int
    ram_bytes: int


def compile_avr(source: Path, mcu: str, out: Path, language: str = "c++") -> Build:
    """avr-gcc for ``mcu`` (the .ino is plain C++), and avr-size's text+data and data+bss."""
    tools()
    std = ["-std=gnu++11"] if language == "c++" else []  # the Arduino IDE's
    return _avr_gcc(source, mcu, out, [*std, "-x", language])


@dataclass(frozen=True)
class ChipFrame:
    """One PCA9685 transaction that wrote LED registers: when, and each channel's pulse (counts;
    0 off, 4096 full on)."""

    sim_s: float
    wall_s: float
    counts: np.ndarray  # (16,)


@dataclass(frozen=True)
class SimLog:
    frames: list[ChipFrame]
    errors: list[str]
    prescale: list[int]
    tx: bytes
    text: str

    def counts(self) -> np.ndarray:
        return np.array([f.counts for f in self.frames]).reshape(-1, 16)


def parse_log(text: str) -> SimLog:
    frames, errors, prescale, tx = [], [], [], bytearray()
    for line in text.splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "frame":
            frames.append(
                ChipFrame(int(parts[1]) / 1e9, int(parts[2]) / 1e9, np.array(parts[3:], dtype=int))
            )
        elif parts[0] == "error":
            errors.append(line)
        elif parts[0] == "prescale":
            prescale.append(int(parts[2]))
        elif parts[0] == "tx":
            tx.append(int(parts[2], 16))
    return SimLog(frames, errors, prescale, bytes(tx), text)


def run_sim(
    harness: Path,
    elf: Path,
    run_ms: float,
    events: tuple[str, ...] = (),
    model: str = "good",
    mcu: str = "atmega328p",
    extra: tuple[str, ...] = (),
) -> SimLog:
    """Run ``elf`` for ``run_ms`` of simulated time (as fast as the simulation goes)."""
    args = [str(harness), "--mcu", mcu, "--run-ms", str(run_ms), "--model", model, *extra]
    for event in events:
        args += ["--at", event]
    done = subprocess.run(
        [*args, str(elf)], check=True, capture_output=True, text=True, timeout=300
    )
    return parse_log(done.stdout)


class LiveSim:
    """The firmware in simavr at wall-clock pace, its USART on a pty at ``link``."""

    def __init__(self, harness: Path, elf: Path, link: Path, log_path: Path):
        self.link = link
        self.log_path = log_path
        self._log = log_path.open("w")
        self.process = subprocess.Popen(
            [str(harness), "--pty", str(link), "--realtime", str(elf)],
            stdin=subprocess.PIPE,
            stdout=self._log,
            stderr=subprocess.PIPE,
        )

    def read(self) -> SimLog:
        self._log.flush()
        return parse_log(self.log_path.read_text())

    def wait_for(self, predicate, timeout_s: float, what: str) -> SimLog:
        deadline = time.monotonic() + timeout_s
        while True:
            log = self.read()
            if predicate(log):
                return log
            if self.process.poll() is not None:
                raise AssertionError(f"the simulation ended while waiting for {what}: {log.text}")
            if time.monotonic() > deadline:
                raise AssertionError(f"no {what} within {timeout_s} s: {log.text[-2000:]}")
            time.sleep(0.05)

    def close(self) -> SimLog:
        if self.process.poll() is None:
            assert self.process.stdin is not None
            self.process.stdin.close()  # the harness ends when its stdin closes
            try:
                self.process.wait(10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        if self.process.stderr is not None:
            self.process.stderr.close()
        log = self.read()
        self._log.close()
        return log


@contextmanager
def live_sim(harness: Path, elf: Path, folder: Path) -> Iterator[LiveSim]:
    sim = LiveSim(harness, elf, folder / "arduino-tty", folder / "live.log")
    try:
        sim.wait_for(lambda log: "ready " in log.text, 30, "pty")
        sim.wait_for(lambda log: len(log.frames) >= 1, 30, "the firmware's PCA9685 set-up")
        yield sim
    finally:
        sim.close()


def chip_columns(counts16: np.ndarray, channels: tuple[int, ...]) -> np.ndarray:
    """(frames, 16) chip channels -> (frames, 12) in JOINT_NAMES order."""
    return np.asarray(counts16)[:, list(channels)]


PROBE_EXPECTED = re.compile(
    r"08 18 28 28 28 \| 08 20 \| 08 18 28 10 40 50 01 58 01 \| C08 18 (\d+) C08 18 (\d+) \n"
)
