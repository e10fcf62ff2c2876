#!/usr/bin/env python3
"""Reads a JUnit XML file with junitparser (a standard reader, as a CI system would) and
exits 1 unless it parses and no test case failed or erred (a case skipped as not judged
on a disturbed machine is shown, and is no failure). Prints a line per case.

    python3 scripts/check_junit.py runs/paper-junit.xml
"""

import sys

from junitparser import Error, Failure, JUnitXml, Skipped


def main(path: str) -> int:
    xml = JUnitXml.fromfile(path)
    cases = bad = 0
    for suite in xml:
        for case in suite:
            cases += 1
            problems = [r for r in case.result if isinstance(r, (Failure, Error))]
            bad += bool(problems)
            skipped = [r for r in case.result if isinstance(r, Skipped)]
            verdict = "FAIL" if problems else "n/a " if skipped else "pass"
            print("%s  %s / %s  %.1f s%s" % (
                verdict, suite.name, case.name, case.time or 0.0,
                "".join("  (%s)" % p.message for p in problems + skipped)))
    print("%d cases, %d failed or in error" % (cases, bad))
    return 0 if cases > 0 and bad == 0 else 1


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: check_junit.py RESULTS.xml")
    sys.exit(main(sys.argv[1]))
