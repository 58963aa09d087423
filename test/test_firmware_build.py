"""The STM32 firmware cross-builds with arm-none-eabi-gcc and fits the F103C8 (64 KB flash, 20 KB RAM)."""
from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

FIRMWARE = Path(__file__).resolve().parents[1] / 'firmware'


@pytest.mark.skipif(shutil.which('arm-none-eabi-gcc') is None,
                    reason='arm-none-eabi-gcc missing (scripts/setup installs gcc-arm-none-eabi)')
@pytest.mark.timeout(180)
def test_firmware_cross_builds_and_fits(tmp_path):
    out = subprocess.run(['make', '-s', '-C', str(FIRMWARE), f'BUILD={tmp_path}'], capture_output=True,
                         text=True, timeout=170)
    assert out.returncode == 0, out.stdout + out.stderr
    m = re.search(r'flash (\d+) / 65536 bytes .* RAM (\d+) / 20480 bytes', out.stdout)
    assert m, out.stdout
    flash, ram = int(m.group(1)), int(m.group(2))
    assert 2000 < flash <= 65536 and ram + 2048 <= 20480
    image = (tmp_path / 'firmware.bin').read_bytes()
    # Vector table: initial stack pointer at the top of the 20 KB RAM, reset handler in flash (Thumb).
    sp, reset = int.from_bytes(image[0:4], 'little'), int.from_bytes(image[4:8], 'little')
    assert sp == 0x20005000 and 0x08000000 < reset < 0x08010000 and reset & 1
    assert len(image) == flash


@pytest.mark.timeout(300)
def test_firmware_host_tests_fuzz_smoke_and_corpus(tmp_path):
    """`make test`: the logic's unit tests, the fuzz run (ASan + UBSan, the Makefile's 20000 inputs)
    and the regression corpus."""
    out = subprocess.run(['make', '-s', '-C', str(FIRMWARE), 'test', f'BUILD={tmp_path}', 'FUZZ_INPUTS=20000'],
                         capture_output=True, text=True, timeout=280)
    assert out.returncode == 0, out.stdout + out.stderr
    assert re.search(r'\d+ passed, 0 failed', out.stdout), out.stdout
    runs = re.findall(r'inputs (\d+) seconds [\d.]+ per_second \d+ findings (\d+)', out.stdout)
    corpus = sorted((FIRMWARE / 'test' / 'corpus').glob('*.bin'))
    assert [int(n) for n, _ in runs] == [20000, len(corpus)] and all(f == '0' for _, f in runs), out.stdout
    assert 'runtime error' not in out.stderr and 'Sanitizer' not in out.stderr, out.stderr
