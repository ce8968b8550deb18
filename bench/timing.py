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


def paired_medians(function, reference, repeat, rounds=5):
    """Seconds: the medians of `function` and of `reference`, timed in alternating rounds of
    `repeat` // `rounds` calls each, each round after one warm-up call, so that a change in the
    machine's load weighs on both alike and their ratio holds."""
    block = max(1, repeat // rounds)
    times = ([], [])
    for _ in range(rounds):
        for timed, out in ((reference, times[1]), (function, times[0])):
            timed()
            for _ in range(block):
                start = time.perf_counter()
                timed()
                out.append(time.perf_counter() - start)
    return statistics.median(times[0]), statistics.median(times[1])
