"""Hold a CPU wake-up latency request (Linux PM QoS, ``/dev/cpu_dma_latency``) while a graph runs.

Usage: python -m pam_graph.cpu_latency [--max-latency-us 0]

While the file is held open with a value, the kernel's cpuidle governor keeps every idle CPU in an
idle state whose exit latency is at most that value; 0 keeps idle CPUs polling instead of halting.
It is the usual knob of real-time Linux set-ups (``cyclictest`` sets it too), and on the real
device it keeps the cores out of deep C-states. On a virtual machine it matters more: a halted
virtual CPU is descheduled by the host, and the next message for a thread on it waits until the
host runs it again. On this development VM (``haltpoll`` cpuidle driver) one DDS hop between two
Python nodes took 0.32 ms p50 with halting, 0.09 ms without (docs/BENCHMARKS.md). The price:
idle CPUs spin (they stay idle for the guest's scheduler and its accounting, but the host sees
them busy), so ``scripts/run.sh`` holds the request only for the length of a run
(``PAM_CPU_LATENCY=auto|off|N``).

The request lasts until this process exits (SIGTERM/SIGINT end it; so does being killed: the
kernel drops the request with the file). Exit codes: 0 after a signal; 2 if the file cannot be
opened or written (not Linux, no permission: it needs root), or bad usage.
"""

from __future__ import annotations

import argparse
import os
import signal
import struct
import sys

#: The PM QoS device: a request holds while the file is open (Documentation/power/pm_qos_interface).
DEVICE = "/dev/cpu_dma_latency"


def open_request(max_latency_us: int, device: str) -> int:
    """Open ``device`` and write the request (a binary s32, microseconds); returns the file
    descriptor, which holds the request until it is closed. Raises OSError."""
    fd = os.open(device, os.O_WRONLY)
    try:
        os.write(fd, struct.pack("i", max_latency_us))
    except OSError:
        os.close(fd)
        raise
    return fd


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="pam_graph.cpu_latency", description=__doc__.split("\n\n")[0])
    p.add_argument("--max-latency-us", type=int, default=0,
                   help="longest CPU wake-up latency allowed [us] (default 0: idle CPUs poll)")
    args = p.parse_args(argv)
    if not 0 <= args.max_latency_us <= 2_000_000_000:
        p.error("--max-latency-us: 0 .. 2e9")
    try:
        fd = open_request(args.max_latency_us, DEVICE)
    except OSError as exc:
        print(f"[cpu_latency] {DEVICE}: {exc}", file=sys.stderr)
        return 2
    # Blocked, then waited for: a signal that comes before the wait is not lost.
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM, signal.SIGINT})
    print(f"[cpu_latency] holding {DEVICE} = {args.max_latency_us} us", file=sys.stderr, flush=True)
    signal.sigwait({signal.SIGTERM, signal.SIGINT})
    os.close(fd)
    return 0


if __name__ == "__main__":
    sys.exit(main())
