#!/usr/bin/env python3
"""The pneuma stack on one machine, for the scripts that run it (scripts/demo, scripts/rate-sweep
through scripts/lib/stack.sh; scripts/soak imports this module).

  stack.py config SRC DST SECTION.KEY=VALUE...   write SRC (daemon/pneumad.example.toml) to DST
                                                 with each SECTION's KEY set to VALUE, a TOML
                                                 literal as written ('"vcan0"', 20, true);
                                                 exit 2 when a key is not in its section
  stack.py free-ports N                          N free UDP ports on 127.0.0.1, one a line

As a module: set_keys() (the same edit), free_udp_port(), and Stack, which starts processes
(stdout and stderr to files), stops them with a signal and a bounded wait (SIGKILL after it) and
stops whatever still runs when the `with` block ends, Ctrl-C and SIGTERM included. The shell
side (stack.sh) runs the processes itself and calls this file only for the config and the ports.
"""

import re
import signal
import socket
import subprocess
import sys


def set_keys(text, settings, source="the config"):
    """TOML text with, for each ((section, key), value) of settings, the first `key = ...` line
    of [section] replaced by `key = value` (value: a TOML literal). KeyError when absent."""
    for (section, key), value in settings:
        pattern = re.compile(
            r"(^\[" + re.escape(section) + r"\]\n(?:(?!^\[).*\n)*?)^" + re.escape(key) + r" = .*$", re.M
        )
        text, n = pattern.subn(lambda m: m.group(1) + f"{key} = {value}", text, count=1)
        if n != 1:
            raise KeyError(f"key {section}.{key} not found in {source}")
    return text


def write_config(src, dst, settings):
    """src with set_keys(settings) written to dst."""
    with open(src) as f:
        text = f.read()
    with open(dst, "w") as f:
        f.write(set_keys(text, settings, str(src)))
    return dst


def free_udp_port():
    """A UDP port on 127.0.0.1 that was free a moment ago (the kernel's pick)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_udp_ports(n):
    """n distinct free UDP ports (all bound at once, so they differ)."""
    sockets = []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sockets.append(s)
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in sockets]
    finally:
        for s in sockets:
            s.close()


class Stack:
    """Processes started with spawn(), stopped with stop(); on leaving the `with` block (normal
    end, exception, Ctrl-C, or SIGTERM, which is turned into SystemExit) every one still running
    gets SIGINT and, after stop_timeout s, SIGKILL."""

    def __init__(self, out, env=None, log=print, stop_timeout=20):
        self.out, self.env, self.log, self.stop_timeout = out, env, log, stop_timeout
        self.procs = {}
        self._files = []

    def __enter__(self):
        self._old_term = signal.signal(signal.SIGTERM, lambda sig, frame: sys.exit(128 + sig))
        return self

    def __exit__(self, *exc):
        for name in [n for n, p in self.procs.items() if p.poll() is None]:
            self.stop(name, signal.SIGINT)
        for f in self._files:
            f.close()
        signal.signal(signal.SIGTERM, self._old_term)
        return False

    def spawn(self, name, argv, stdout, stderr):
        """Start argv (cwd: the output folder) with stdout and stderr to these files."""
        out_file, err_file = open(stdout, "w"), open(stderr, "w")
        self._files += [out_file, err_file]
        self.log(f"start {name}: {' '.join(str(a) for a in argv)}")
        proc = subprocess.Popen([str(a) for a in argv], stdout=out_file, stderr=err_file, env=self.env, cwd=self.out)
        self.procs[name] = proc
        return proc

    def stop(self, name, sig, timeout=None):
        """Send sig unless it has exited; SIGKILL when it is still there timeout s later."""
        proc, timeout = self.procs[name], timeout or self.stop_timeout
        if proc.poll() is None:
            proc.send_signal(sig)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.log(f"{name} did not stop within {timeout} s of {signal.Signals(sig).name}: SIGKILL")
            proc.kill()
            proc.wait()


def main(argv):
    if len(argv) >= 3 and argv[0] == "config":
        settings = []
        for arg in argv[3:]:
            name, sep, value = arg.partition("=")
            section, dot, key = name.rpartition(".")
            if not sep or not dot:
                sys.exit(f"stack.py config: not SECTION.KEY=VALUE: {arg}")
            settings.append(((section, key), value))
        try:
            write_config(argv[1], argv[2], settings)
        except KeyError as e:
            print(f"stack.py config: {e.args[0]}", file=sys.stderr)
            return 2
        return 0
    if len(argv) == 2 and argv[0] == "free-ports" and argv[1].isdigit():
        print("\n".join(map(str, free_udp_ports(int(argv[1])))))
        return 0
    print(__doc__, file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
