"""Helpers shared by the benchmark scripts (run as scripts, so this folder is on sys.path)."""


def rss_mb() -> float:
    """Resident set size of this process [MiB] (Linux /proc)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")
