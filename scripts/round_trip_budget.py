#!/usr/bin/env python3
"""Where a round trip's time goes, from a scheduler trace: every thread hand-off of it.

Input: the text of `perf sched timehist -w` (wake-up events and one line per switch-out
with wait, scheduling delay and run time) recorded while a 2 kHz ping-pong ran, e.g. the
`dds_loop` bench's round-trip phase (docs/benchmarks.md, "Where the round trip's time
goes" says how to record it). A round trip starts when the timer wakes the thread named
--start (the rig, or `ddsperf ping`'s main thread) and follows the chain of wake-ups it
causes: each thread, once running, wakes the next one (by a doorbell, a socket it writes
to, a UDP datagram it sends), until a thread named --end in the starting process is
woken and switches out. Each hop is one thread's share: from its wake-up to the wake-up
it gives the next thread, split into the scheduling delay (woken, not yet running), its
own run time, and the rest (it ran, slept and ran again before passing the sample on).

A chain is dropped (and counted) when a hop wakes no thread within 5 ms, or when it would
continue through a thread that was already running (no wake-up to follow: the sample
was picked up by a thread in its loop).

Usage: round_trip_budget.py TRACE --start COMM --end COMM [--sides PING,PONG] [--title T]
Prints a Markdown table: per hop the median scheduling delay, run time, other and hop
total [us], and the median round trip.
"""
import argparse
import re
import statistics
import sys
from bisect import bisect_left

WAKE = re.compile(r"^\s*(\d+\.\d+)\s+\[(\d+)\]\s+(.*?)\s+awakened: (.+?)\[(\d+)(?:/(\d+))?\]")
RUN = re.compile(r"^\s*(\d+\.\d+)\s+\[(\d+)\]\s+(.+?)\[(\d+)(?:/(\d+))?\]\s+([\d.]+)\s+([\d.]+)\s+([\d.]+)\s*$")
# Kernel threads a hop may wake besides the next one (deferred work): not the sample's path.
KERNEL = ("kworker", "ksoftirqd", "rcu", "migration", "kcompactd", "kdamond")
TASK = re.compile(r"(.+?)\[(\d+)(?:/(\d+))?\]$")


def parse(lines):
    """Wake events (t, waker tid or None, wakee tid), run records per tid (end, run [s]),
    names per tid and the process of each tid."""
    wakes, runs, names, pid_of = [], {}, {}, {}
    for line in lines:
        m = WAKE.match(line)
        if m:
            t, waker = float(m.group(1)), m.group(3).strip()
            wm = TASK.match(waker)
            waker_tid = int(wm.group(2)) if wm else None
            if wm:
                names[waker_tid] = wm.group(1).strip()
                pid_of[waker_tid] = int(wm.group(3) or wm.group(2))
            tid = int(m.group(5))
            names[tid] = m.group(4).strip()
            pid_of[tid] = int(m.group(6) or m.group(5))
            wakes.append((t, waker_tid, tid))
            continue
        m = RUN.match(line)
        if m:
            tid = int(m.group(4))
            names[tid] = m.group(3).strip()
            pid_of[tid] = int(m.group(5) or m.group(4))
            runs.setdefault(tid, []).append((float(m.group(1)), float(m.group(8)) * 1e-3))
    return wakes, runs, names, pid_of


def run_between(runs, tid, a, b):
    """Time [s] thread `tid` was on a CPU within [a, b], and the start of its first run."""
    total, first = 0.0, None
    for end, length in runs.get(tid, []):
        start = end - length
        if end < a or start > b:
            continue
        lo, hi = max(start, a), min(end, b)
        if hi > lo:
            total += hi - lo
            first = lo if first is None else first
    return total, first


def chains(wakes, runs, names, pid_of, start_comm, end_comm):
    by_waker = {}
    for i, (t, waker, wakee) in enumerate(wakes):
        if waker is not None:
            by_waker.setdefault(waker, []).append((t, wakee))
    times = {k: [t for t, _ in v] for k, v in by_waker.items()}
    ends = {k: [e for e, _ in v] for k, v in runs.items()}
    starts = [(t, wakee) for t, waker, wakee in wakes
              if names.get(wakee) == start_comm and (waker is None or names.get(waker, "").startswith(("swapper", "<idle>")))]
    done, dropped = [], 0
    for t0, rig in starts:
        home = pid_of[rig]
        cur, tw, hops, ok = rig, t0, [], False
        for _ in range(16):
            if names.get(cur) == end_comm and pid_of.get(cur) == home and hops:
                # The last hop: until it switches out.
                e = ends.get(cur, [])
                j = bisect_left(e, tw)
                if j == len(e):
                    break
                t_end = e[j]
                ran, first = run_between(runs, cur, tw, t_end)
                sched = (first - tw) if first is not None else 0.0
                hops.append((cur, sched, ran, t_end - tw))
                ok = True
                break
            ts = times.get(cur, [])
            j = bisect_left(ts, tw)
            nxt = None
            while j < len(ts) and ts[j] - tw < 5e-3:
                cand = by_waker[cur][j][1]
                if cand != cur and not names.get(cand, "").startswith(KERNEL):
                    nxt = (ts[j], cand)
                    break
                j += 1
            if nxt is None:
                break
            ran, first = run_between(runs, cur, tw, nxt[0])
            sched = (first - tw) if first is not None else 0.0
            hops.append((cur, sched, ran, nxt[0] - tw))
            cur, tw = nxt[1], nxt[0]
        if ok:
            done.append(hops)
        else:
            dropped += 1
    return done, dropped


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("trace")
    ap.add_argument("--start", required=True, help="comm of the thread the timer wakes")
    ap.add_argument("--end", required=True, help="comm of the last thread, in the starting process")
    ap.add_argument("--title", default="round trip")
    ap.add_argument("--sides", default="ping side,pong side",
                    help="names of the starting process and of the other one(s), comma-separated")
    a = ap.parse_args()
    with open(a.trace) as f:
        wakes, runs, names, pid_of = parse(f)
    done, dropped = chains(wakes, runs, names, pid_of, a.start, a.end)
    if not done:
        sys.exit(f"no complete round trip found ({dropped} dropped): check --start/--end")
    # Keep the most common route (hop count and threads), so hops line up.
    routes = {}
    for h in done:
        routes.setdefault(tuple(x[0] for x in h), []).append(h)
    route, same = max(routes.items(), key=lambda kv: len(kv[1]))
    home, other = a.sides.split(",", 1)
    proc = {pid: (home if pid == pid_of[route[0]] else other) for pid in set(pid_of.values())}
    us = lambda v: statistics.median(v) * 1e6
    print(f"\n{a.title}: {len(same)} round trips on the most common route "
          f"({len(done)} complete, {len(done) - len(same)} on other routes, {dropped} not followed)\n")
    print("| hop | thread (process) | sched delay [us] | running [us] | other [us] | hop [us] |")
    print("|---|---|---|---|---|---|")
    for i, tid in enumerate(route):
        col = [h[i] for h in same]
        s, r, tot = us([c[1] for c in col]), us([c[2] for c in col]), us([c[3] for c in col])
        print(f"| {i + 1} | {names[tid]} ({proc.get(pid_of[tid], pid_of[tid])}) | {s:.1f} | {r:.1f} | "
              f"{max(tot - s - r, 0.0):.1f} | {tot:.1f} |")
    totals = [sum(c[3] for c in h) for h in same]
    print(f"| | **round trip (median of the sums)** | | | | **{us(totals):.1f}** |")


if __name__ == "__main__":
    main()
