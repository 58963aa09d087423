"""Fuzz campaign against the firmware's frame decoder and controller (firmware/test/fuzz.c), built with
AddressSanitizer and UBSan: random bytes, mutated valid frames (bit flips, byte changes, truncation,
insertion, deletion, COBS code bytes, wrong CRC, valid CRC over a wrong length or field), sequence
jumps, reordered and replayed frames, HELLO storms; every input checked against the harness's own
COBS/CRC, HELLO and sequence rules and the command watchdog (see the harness's header).

    python3 bench/fuzz_firmware.py                   # 10 million inputs; writes bench/RESULTS.md section fuzz_firmware
    python3 bench/fuzz_firmware.py --inputs 100000   # a shorter run, no RESULTS.md update

Inputs that found anything are written to firmware/test/corpus/ (the regression corpus that
``make -C firmware test`` replays). The harness's process exits at the first sanitizer report.
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'bench'))

from _results import write_section  # noqa: E402

FIRMWARE = ROOT / 'firmware'
CORPUS = FIRMWARE / 'test' / 'corpus'
FULL_INPUTS = 10_000_000


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--inputs', type=int, default=FULL_INPUTS)
    parser.add_argument('--seed', type=int, default=2026)
    args = parser.parse_args(argv)
    subprocess.run(['make', '-s', '-C', str(FIRMWARE), 'fuzz'], check=True)
    CORPUS.mkdir(exist_ok=True)
    load_before = os.getloadavg()
    cmd = [str(FIRMWARE / 'build' / 'host' / 'fuzz'), '-n', str(args.inputs), '-s', str(args.seed),
           '-o', str(CORPUS)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    load_after = os.getloadavg()
    sys.stderr.write(proc.stderr[-4000:])
    summary = re.search(r'inputs (\d+) seconds ([\d.]+) per_second (\d+) findings (\d+) collisions (\d+)',
                        proc.stdout)
    sanitizer = re.findall(r'(AddressSanitizer|runtime error|UndefinedBehaviorSanitizer)[^\n]*', proc.stderr)
    if summary is None:
        print(f'the harness did not finish (exit {proc.returncode}): {sanitizer[:3]}')
        inputs = seconds = rate = 0
        findings, collisions = -1, 0
    else:
        inputs, seconds, rate, findings, collisions = (int(summary[1]), float(summary[2]), int(summary[3]),
                                                       int(summary[4]), int(summary[5]))
    corpus = sorted(p.name for p in CORPUS.glob('*.bin'))
    body = f"""## fuzz_firmware: the firmware's decoder and controller under ASan + UBSan

`python3 bench/fuzz_firmware.py` (harness `firmware/test/fuzz.c`, `make -C firmware fuzz`; seed {args.seed}).
Load average {load_before[0]:.1f} before, {load_after[0]:.1f} after (2 cores, shared).

| inputs tried | seconds | inputs per second | sanitizer reports | findings | CRC-16 collisions |
| ---: | ---: | ---: | ---: | ---: | ---: |
| {inputs:,} | {seconds:.0f} | {rate:,} | {len(sanitizer)} | {findings} | {collisions} |

A finding is an oracle failing (a frame accepted that its bytes do not make, a HELLO or COMMAND
handled against the protocol, the drive running past the watchdog timeout, a non-finite duty); a
CRC-16 collision is a mutated frame whose CRC still held (accepted, and correctly so: its bytes are a
valid frame; about 1 in 65536 multi-bit errors). Regression corpus `firmware/test/corpus/`
({len(corpus)} inputs, replayed by `make -C firmware test`): `nan-duty-huge-gains-*`, from the harness's
first runs, found that a HELLO with gains near 3e38 (accepted then: finite and >= 0) made the PID's
terms overflow to a NaN duty; HELLO now rejects gains above 1000. Open findings: {findings}.
"""
    print(body)
    if args.inputs >= FULL_INPUTS:
        write_section('fuzz_firmware', body)
    return 0 if findings == 0 and not sanitizer and proc.returncode == 0 else 1


if __name__ == '__main__':
    sys.exit(main())
