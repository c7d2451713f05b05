#!/usr/bin/env python3
"""The markdown table of one bench/servo_vs_cyclictest.sh run (its JSON lines file).

A tick "> 200 us late" is one that started more than 200 us after its deadline, or a deadline
skipped after a stall (both tools skip the deadlines that passed during a stall rather than run
them back to back; cyclictest's are counted from its histogram, see peers/cyclictest/stats.py).
"""
import json
import sys


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: servo_vs_cyclictest_table.py RUN.jsonl")
    rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
    head = next((r for r in rows if "started_utc" in r), None)
    tail = next((r for r in rows if "ended_utc" in r), None)
    runs = [r for r in rows if "who" in r]
    if head is None or tail is None or len(runs) % 2:
        sys.exit(f"{sys.argv[1]}: incomplete run (need start, end and pairs of cyclictest/loop lines)")
    cpu = head["cpu"]
    print(f"{head['started_utc']} to {tail['ended_utc']}, kernel {head['kernel']}, {head['nproc']} CPUs, "
          f"both SCHED_FIFO 80 + mlockall + cpu_dma_latency 0, {'unpinned' if cpu == 'none' else 'pinned to CPU ' + cpu}; "
          f"loadavg {head['loadavg'].split()[0]} at start, {tail['loadavg'].split()[0]} at end")
    print()
    print("| rate | | s | ticks | > 200 us late (incl. skipped) | lateness p50 | p99 | max | compute p99 |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in runs:
        rate = f"{r['rate_hz'] / 1000:g} kHz"
        if r["who"] == "cyclictest":
            late = r["late_over_200us"] + r["skipped_deadlines"]
            detail = f"{late} ({r['late_over_200us']} late + {r['skipped_deadlines']} skipped)"
            print(f"| {rate} | cyclictest | {r['seconds']} | {r['ticks']} | {detail} | {r['lateness_p50_us']} us "
                  f"| {r['lateness_p99_us']} us | {r['lateness_max_us']} us | |")
        else:
            skipped = r["skipped_deadlines"]
            late = r["deadline_misses"]
            detail = f"{late} ({late - skipped} late + {skipped} skipped)"
            print(f"| {rate} | servo loop, `{r['controller']}` | {r['seconds']} | {r['ticks']} | {detail} "
                  f"| {r['lateness_p50_us']:g} us | {r['lateness_p99_us']:g} us | {r['lateness_max_us']:.0f} us "
                  f"| {r['compute_p99_us']:g} us |")


if __name__ == "__main__":
    main()
