"""Timing shared by the benchmarks."""

import statistics
import time


def median_and_min(function, repeat):
    """Seconds: the median and the minimum of `repeat` timed calls, after one warm-up call."""
    function()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times), min(times)
