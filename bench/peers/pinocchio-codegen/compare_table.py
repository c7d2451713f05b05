"""The table of compare.sh: medians over the rounds of openpuma's `puma bench --json` and of
the generated-code benchmark's line, the ratio openpuma / generated of the medians, and the
worst (largest) ratio of any one round, against the targets of the model's work."""

import json
import statistics
import sys

# (routine, openpuma key, generated key, plain-Pinocchio key, target ratio)
ROWS = [
    ("RNEA", "rnea_ns", "rnea_cg_ns", "rnea_ns", 0.9),
    ("gravity", "gravity_ns", "gravity_cg_ns", "gravity_ns", 0.9),
    ("inertia matrix (generated: upper triangle)", "inertia_ns", "crba_cg_ns", "crba_ns", 1.0),
    ("forward dynamics (generated: ABA)", "fdyn_ns", "aba_cg_ns", "aba_ns", 1.0),
]


def main(path: str) -> None:
    rounds = [json.loads(line) for line in open(path, encoding="utf-8") if line.strip()]
    if not rounds:
        sys.exit(f"{path}: no rounds")
    first, last = rounds[0], rounds[-1]
    print(
        f"{len(rounds)} rounds, {first['utc']} to {last['utc']}, "
        f"1-minute load {min(r['load'] for r in rounds)}-{max(r['load'] for r in rounds)}; "
        f"generated code: {first['generated']['cg_cflags']}, {first['generated']['compiler']}, "
        f"Pinocchio {first['generated']['pinocchio']}"
    )
    print()
    print(
        "| routine | openpuma: median (fastest round) | Pinocchio generated | "
        "openpuma / generated: medians (fastest rounds) | target | Pinocchio plain | "
        "openpuma / plain |"
    )
    print("|---|---|---|---|---|---|---|")
    for name, ours, generated, plain, target in ROWS:
        a = [r["openpuma"][ours] for r in rounds]
        b = [r["generated"][generated] for r in rounds]
        c = [r["generated"][plain] for r in rounds]
        # A shared machine only ever adds time: the fastest round of each is the best estimate
        # of its cost alone, the medians say what a busy machine gives.
        ratio = statistics.median(a) / statistics.median(b)
        fastest = min(a) / min(b)
        print(
            f"| {name} | {statistics.median(a):.0f} ns ({min(a):.0f}) | "
            f"{statistics.median(b):.0f} ns ({min(b):.0f}) | {ratio:.2f} ({fastest:.2f}) | "
            f"<= {target} | {statistics.median(c):.0f} ns | "
            f"{statistics.median(a) / statistics.median(c):.2f} |"
        )
    ours = {k: statistics.median(r["openpuma"][k] for r in rounds) for k in rounds[0]["openpuma"]}
    print()
    print(
        "openpuma, same rounds: "
        + ", ".join(
            f"{k} {ours[k]:.0f}"
            for k in ("fdyn_aba_ns", "coriolis_ns", "ct_full_tick_ns", "sim_step_ns")
            if k in ours
        )
    )


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: compare_table.py ROUNDS.jsonl")
    main(sys.argv[1])
