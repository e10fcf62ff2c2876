#!/usr/bin/env python3
"""Evaluate .fis files with omnifuzz and with fuzzylite (pyfuzzylite), side by side.

    python3 -m venv /tmp/fl && /tmp/fl/bin/pip install pyfuzzylite
    cargo build --release
    /tmp/fl/bin/python scripts/compare-fuzzylite.py fis/force.fis fis/angle.fis

For each system: the same seeded random rows (inside the input ranges, so that neither
engine's clamping rule matters) go through `omnifuzz fis eval` (exact centroid) and
through fuzzylite with a sampled centroid at each --resolution. The script prints the
largest difference as a fraction of the output range, and fuzzylite's time per row.
fuzzylite's error should shrink with its resolution, towards omnifuzz's answer.

pyfuzzylite reads no .fis, so the script translates one into fuzzylite's own engine:
trimf, trapmf, gaussmf, gbellmf, sigmf terms; AND/OR rules with weights and NOT; min/prod
AND, max/probor OR, min/prod implication, max/sum/probor aggregation, centroid only.
"""

import argparse
import random
import re
import subprocess
import sys
import time


def parse_fis(text):
    sections, current = {}, None
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith("%") or line.startswith("#"):
            continue
        m = re.fullmatch(r"\[(\w+)\]", line)
        if m:
            current = m.group(1)
            sections[current] = [] if current == "Rules" else {}
            continue
        if current == "Rules":
            sections[current].append(line)
        elif current is not None and "=" in line:
            key, value = line.split("=", 1)
            sections[current][key.strip()] = value.strip()
    return sections


def unquote(s):
    return s.strip().strip("'")


def numbers(s):
    return [float(v) for v in s.strip().strip("[]").split()]


def term_of(spec):
    # MF1='Z':'trimf',[0 0 0.3]
    m = re.fullmatch(r"'([^']*)'\s*:\s*'(\w+)'\s*,\s*(\[[^\]]*\])", spec)
    if not m:
        sys.exit(f"cannot read membership function {spec!r}")
    name, kind, params = m.group(1), m.group(2), numbers(m.group(3))
    return name, kind, params


def build_engine(sections, resolution):
    import fuzzylite as fl

    system = sections["System"]
    engine = fl.Engine(name=unquote(system.get("Name", "fis")))

    def make_term(name, kind, p):
        if kind == "trimf":
            return fl.Triangle(name, p[0], p[1], p[2])
        if kind == "trapmf":
            return fl.Trapezoid(name, p[0], p[1], p[2], p[3])
        if kind == "gaussmf":
            return fl.Gaussian(name, p[1], p[0])
        if kind == "gbellmf":
            return fl.Bell(name, p[2], p[0], p[1])
        if kind == "sigmf":
            return fl.Sigmoid(name, p[1], p[0])
        sys.exit(f"membership function {kind} is not translated")

    def variables(prefix, count, make):
        out = []
        for i in range(1, count + 1):
            s = sections[f"{prefix}{i}"]
            lo, hi = numbers(s["Range"])
            terms = [term_of(s[f"MF{k}"]) for k in range(1, int(s["NumMFs"]) + 1)]
            out.append(make(unquote(s["Name"]), lo, hi, [make_term(*t) for t in terms]))
        return out

    engine.input_variables = variables(
        "Input",
        int(system["NumInputs"]),
        lambda n, lo, hi, t: fl.InputVariable(name=n, minimum=lo, maximum=hi, lock_range=True, terms=t),
    )
    aggregation = {"max": fl.Maximum(), "sum": fl.UnboundedSum(), "probor": fl.AlgebraicSum()}
    agg = aggregation[unquote(system["AggMethod"])]
    if unquote(system["DefuzzMethod"]) != "centroid":
        sys.exit("only the centroid is compared")
    engine.output_variables = variables(
        "Output",
        int(system["NumOutputs"]),
        lambda n, lo, hi, t: fl.OutputVariable(
            name=n,
            minimum=lo,
            maximum=hi,
            lock_range=False,
            aggregation=agg,
            defuzzifier=fl.Centroid(resolution),
            default_value=(lo + hi) / 2,
            terms=t,
        ),
    )
    tnorm = {"min": fl.Minimum(), "prod": fl.AlgebraicProduct()}
    snorm = {"max": fl.Maximum(), "probor": fl.AlgebraicSum()}
    rules = []
    for line in sections["Rules"]:
        m = re.fullmatch(r"([-\d\s]+),([-\d\s]+)\(([\d.eE+-]+)\)\s*:\s*(\d)", line)
        if not m:
            sys.exit(f"cannot read rule {line!r}")
        ante, cons = [int(v) for v in m.group(1).split()], [int(v) for v in m.group(2).split()]
        weight, connective = float(m.group(3)), " and " if m.group(4) == "1" else " or "
        clause = lambda var, k: f"{var.name} is {'not ' if k < 0 else ''}{var.terms[abs(k) - 1].name}"
        premise = connective.join(
            clause(v, k) for v, k in zip(engine.input_variables, ante) if k != 0
        )
        conclusion = " and ".join(
            clause(v, k) for v, k in zip(engine.output_variables, cons) if k != 0
        )
        rules.append(f"if {premise} then {conclusion}" + (f" with {weight}" if weight != 1.0 else ""))
    engine.rule_blocks = [
        fl.RuleBlock(
            conjunction=tnorm[unquote(system["AndMethod"])],
            disjunction=snorm[unquote(system["OrMethod"])],
            implication=tnorm[unquote(system["ImpMethod"])],
            activation=fl.General(),
            rules=[fl.Rule.create(r, engine) for r in rules],
        )
    ]
    return engine


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("fis", nargs="+", help=".fis files")
    ap.add_argument("--rows", type=int, default=2000, help="random rows per system (default 2000)")
    ap.add_argument("--resolution", default="100,1000,10000", help="fuzzylite centroid resolutions")
    ap.add_argument("--omnifuzz", default="target/release/omnifuzz", help="the omnifuzz binary")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    try:
        import fuzzylite  # noqa: F401
    except ImportError:
        sys.exit("pyfuzzylite is not installed: python3 -m pip install pyfuzzylite")
    print(f"{'system':<22} {'resolution':>10} {'max |Δ| / range':>16} {'fuzzylite µs/row':>17}")
    for path in a.fis:
        sections = parse_fis(open(path).read())
        rng = random.Random(a.seed)
        ranges = [
            numbers(sections[f"Input{i}"]["Range"]) for i in range(1, int(sections["System"]["NumInputs"]) + 1)
        ]
        lo, hi = numbers(sections["Output1"]["Range"])
        rows = [[rng.uniform(r[0], r[1]) for r in ranges] for _ in range(a.rows)]
        stdin = "\n".join(" ".join(repr(x) for x in row) for row in rows) + "\n"
        out = subprocess.run([a.omnifuzz, "fis", "eval", path], input=stdin, capture_output=True, text=True)
        if out.returncode != 0:
            sys.exit(f"omnifuzz fis eval {path} failed: {out.stderr.strip()}")
        exact = [float(line.split()[0]) for line in out.stdout.splitlines() if line.strip()]
        for resolution in [int(r) for r in a.resolution.split(",")]:
            engine = build_engine(sections, resolution)
            t0 = time.perf_counter()
            worst = 0.0
            for row, y in zip(rows, exact):
                for v, x in zip(engine.input_variables, row):
                    v.value = x
                engine.process()
                value = engine.output_variables[0].value
                value = float(value.item() if hasattr(value, "item") else value)
                worst = max(worst, abs(value - y))
            per_row = (time.perf_counter() - t0) / len(rows) * 1e6
            print(f"{path:<22} {resolution:>10} {worst / (hi - lo):>16.2e} {per_row:>17.1f}")


if __name__ == "__main__":
    main()
