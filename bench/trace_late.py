#!/usr/bin/env python3
"""Where the servo loop's late ticks went, from a kernel trace (bench/trace_late.sh).

Reads the text trace (trace_clock mono; sched_switch, sched_wakeup, hrtimer_start/expire,
interrupts, softirqs, IPI vectors) and follows the loop thread `--pid` from each sleep to the
moment it runs again. Its deadline is the sleep timer's soft expiry plus `--spin-us` (the loop
sleeps until that long before the deadline, then spins). For each wake-up that ran more than
`--late-us` after its deadline, and each time the thread was preempted for longer than that,
it prints where the time went and what held the CPU, then a summary by cause. Only the time
after the thread first runs at a real-time priority counts (its start-up before the set-up is
not the loop).

Causes:
  timer-late/idle   the sleep timer's interrupt came late while the CPU was idle: the virtual
                    CPU was halted and the host ran it late (nothing in the guest can fix it but
                    keeping the CPU from halting);
  timer-late/busy   ... while a task ran on that CPU (interrupts not taken: the vCPU was
                    descheduled by the host, or interrupts were off);
  run-late          the timer fired in time but the thread ran late: another task (named) held
                    the CPU, or the thread waited to be moved to another CPU;
  preempted         the thread was switched out while runnable (named by what ran instead);
  stalled-running   no event at all on the thread's CPU for longer than the spin plus
                    `--late-us` while the thread was on it (it runs at most its spin and one
                    tick's compute between sleeps): the virtual CPU itself was not running.
"""
import argparse
import collections
import re
import sys

LINE = re.compile(r"^\s*(?P<comm>.*?)-(?P<pid>\d+)\s+(?:\(\s*[-\d]+\)\s+)?\[(?P<cpu>\d+)\]\s+"
                  r"(?:\S+\s+)?(?P<ts>\d+\.\d+):\s+(?P<event>\w+):\s*(?P<rest>.*)$")
KV = re.compile(r"(\w+)=(\S+)")
SWITCH = re.compile(r"prev_comm=(?P<pcomm>.*?) prev_pid=(?P<ppid>\d+) prev_prio=(?P<pprio>-?\d+) "
                    r"prev_state=(?P<pstate>\S+) ==> next_comm=(?P<ncomm>.*?) next_pid=(?P<npid>\d+) "
                    r"next_prio=(?P<nprio>-?\d+)")
WAKE = re.compile(r"comm=(?P<comm>.*?) pid=(?P<pid>\d+) prio=(?P<prio>-?\d+) target_cpu=(?P<cpu>\d+)")


def parse(path):
    with open(path, errors="replace") as f:
        for line in f:
            if line.startswith("#"):
                continue
            m = LINE.match(line)
            if not m:
                continue
            yield (float(m["ts"]) * 1e9, int(m["cpu"]), m["comm"], int(m["pid"]), m["event"],
                   m["rest"])


def describe_window(events, t0, t1, gap_us):
    """What happened on one CPU between t0 and t1 (ns): tasks by time on CPU, interrupts, the
    longest stretch without any event."""
    tasks = collections.Counter()
    irqs = collections.Counter()
    open_irq = {}
    current, since = None, t0
    last = t0
    longest_gap, gap_at, gap_task = 0.0, None, None
    for (ts, comm, pid, ev, rest) in events:
        if ts < t0 or ts > t1:
            if ts < t0 and ev == "sched_switch":
                m = SWITCH.search(rest)
                if m:
                    current = f"{m['ncomm']}/{m['npid']}"
            continue
        if ts - last > longest_gap:
            longest_gap, gap_at, gap_task = ts - last, last, current
        last = ts
        if ev == "sched_switch":
            m = SWITCH.search(rest)
            if m:
                if current:
                    tasks[current] += ts - since
                current, since = f"{m['ncomm']}/{m['npid']}", ts
        elif ev.endswith("_entry"):
            kv = dict(KV.findall(rest))
            name = ev[:-6] + (":" + kv.get("name", kv.get("vec", "")) if ev in
                              ("irq_handler_entry", "softirq_entry") else "")
            open_irq[ev[:-6]] = (ts, name)
        elif ev.endswith("_exit") and ev[:-5] in open_irq:
            start, name = open_irq.pop(ev[:-5])
            irqs[name] += ts - start
    if t1 - last > longest_gap:
        longest_gap, gap_at, gap_task = t1 - last, last, current
    if current:
        tasks[current] += t1 - since
    parts = []
    if tasks:
        parts.append("on CPU: " + ", ".join(f"{k} {v / 1e3:.0f} us" for k, v in tasks.most_common(4)))
    if irqs:
        parts.append("irq: " + ", ".join(f"{k} {v / 1e3:.0f} us" for k, v in irqs.most_common(4)))
    if longest_gap / 1e3 >= gap_us:
        parts.append(f"no event for {longest_gap / 1e3:.0f} us (while {gap_task or '?'} was current)")
    return "; ".join(parts) or "no events", tasks, gap_task, longest_gap


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trace", required=True)
    ap.add_argument("--pid", type=int, required=True, help="the loop thread's id")
    ap.add_argument("--spin-us", type=float, required=True)
    ap.add_argument("--late-us", type=float, default=50.0)
    ap.add_argument("--show", type=int, default=40, help="late wake-ups listed in full")
    a = ap.parse_args()
    L = a.pid
    late_ns = a.late_us * 1e3
    per_cpu = collections.defaultdict(lambda: collections.deque())
    keep_ns = 20e6
    cycle = None            # the loop's current sleep: softexpires, timer, fire time, fired cpu
    preempt = None          # (ts, cpu, by) when switched out runnable
    n_cycles = 0
    lat_hist = collections.Counter()
    causes = collections.Counter()
    holders = collections.Counter()
    shown = 0
    n_events = 0
    loop_cpus = collections.Counter()
    first_ts = None
    current = {}
    last_ts = {}
    stall_ns = (a.spin_us + a.late_us) * 1e3
    realtime = False
    for (ts, cpu, comm, pid, ev, rest) in parse(a.trace):
        if not realtime:
            if ev == "sched_switch":
                m = SWITCH.search(rest)
                realtime = bool(m) and int(m["npid"]) == L and int(m["nprio"]) < 100
            if not realtime:
                continue
        n_events += 1
        first_ts = first_ts or ts
        if current.get(cpu) == L and cpu in last_ts and ts - last_ts[cpu] > stall_ns:
            causes["stalled-running"] += 1
            if shown < a.show:
                shown += 1
                print(f"{last_ts[cpu] / 1e9:.6f} stalled {(ts - last_ts[cpu]) / 1e3:.0f} us on cpu {cpu} while the loop "
                      f"was on it (next event: {ev} {rest[:60]})")
        last_ts[cpu] = ts
        q = per_cpu[cpu]
        q.append((ts, comm, pid, ev, rest))
        while q and q[0][0] < ts - keep_ns:
            q.popleft()
        if ev == "hrtimer_start" and pid == L and "hrtimer_wakeup" in rest:
            kv = dict(KV.findall(rest))
            soft = float(kv.get("softexpires", kv.get("expires", "0")))
            cycle = {"soft": soft, "timer": kv.get("hrtimer"), "fire": None, "fire_cpu": None}
        elif ev == "hrtimer_expire_entry" and cycle and cycle["fire"] is None:
            kv = dict(KV.findall(rest))
            if kv.get("hrtimer") == cycle["timer"]:
                cycle["fire"] = float(kv.get("now", ts))
                cycle["fire_cpu"] = cpu
        elif ev == "sched_switch":
            m = SWITCH.search(rest)
            if not m:
                continue
            current[cpu] = int(m["npid"])
            if int(m["ppid"]) == L and m["pstate"].startswith("R"):
                preempt = (ts, cpu, f"{m['ncomm']}/{m['npid']}")
            if int(m["npid"]) != L:
                continue
            loop_cpus[cpu] += 1
            if preempt is not None:
                p_ts, p_cpu, by = preempt
                preempt = None
                if ts - p_ts > late_ns:
                    causes["preempted"] += 1
                    holders[by] += 1
                    if shown < a.show:
                        shown += 1
                        text = describe_window(per_cpu[p_cpu], p_ts, ts, a.late_us)[0]
                        print(f"{p_ts / 1e9:.6f} preempted {(ts - p_ts) / 1e3:.0f} us on cpu {p_cpu} by {by} ({text})")
            if cycle is None or cycle["fire"] is None:
                cycle = None
                continue
            n_cycles += 1
            deadline = cycle["soft"] + a.spin_us * 1e3
            late = ts - deadline
            lat_hist[max(0, int(late // 1e3))] += 1
            if late > late_ns:
                timer_late = cycle["fire"] - cycle["soft"]
                run_late = ts - cycle["fire"]
                window_cpu = cycle["fire_cpu"]
                text, tasks, gap_task, gap = describe_window(per_cpu[window_cpu], cycle["soft"], ts, a.late_us)
                if timer_late > run_late:
                    idle = gap_task is None or gap_task.startswith("swapper") or gap_task.startswith("<idle>")
                    cause = "timer-late/idle" if idle else "timer-late/busy"
                    if not idle:
                        holders[gap_task] += 1
                else:
                    cause = "run-late"
                    others = [k for k in tasks if not k.endswith(f"/{L}") and not k.startswith("swapper")]
                    for k in others[:1]:
                        holders[k] += 1
                    if cpu != window_cpu:
                        cause = "run-late/other-cpu"
                causes[cause] += 1
                if shown < a.show:
                    shown += 1
                    print(f"{deadline / 1e9:.6f} late {late / 1e3:.0f} us [{cause}]: timer {timer_late / 1e3:+.0f} us "
                          f"(cpu {window_cpu}), then {run_late / 1e3:.0f} us to run (cpu {cpu}); {text}")
            cycle = None
    if n_events == 0:
        sys.exit(f"{a.trace}: no trace events parsed")
    total_late = sum(causes.values())
    print()
    print(f"loop thread {L}: {n_cycles} wake-ups traced, on cpus {dict(loop_cpus)}")
    above = lambda us: sum(c for b, c in lat_hist.items() if b >= us)
    print(f"wake-ups later than 50/100/200 us after the deadline: {above(50)}/{above(100)}/{above(200)}")
    print(f"late events (> {a.late_us:.0f} us) by cause: " + (", ".join(f"{k} {v}" for k, v in causes.most_common()) or "none"))
    if holders:
        print("tasks holding the CPU: " + ", ".join(f"{k} {v}" for k, v in holders.most_common(8)))
    if total_late == 0 and n_cycles == 0:
        sys.exit("the loop thread never slept on a timer in this trace (wrong --pid?)")


if __name__ == "__main__":
    main()
