#!/usr/bin/env python3
"""Compares two map.csv files column by column: every column the old file
has must hold the same text in the new one, row for row; columns only the
new file has are listed. Exits 1 on any difference.

    scripts/map-diff.py OLD/map.csv NEW/map.csv
"""
import csv
import sys

old = list(csv.DictReader(open(sys.argv[1])))
new = list(csv.DictReader(open(sys.argv[2])))
if len(old) != len(new):
    sys.exit(f"row counts differ: {len(old)} vs {len(new)}")
cols = list(old[0].keys())
missing = [c for c in cols if c not in new[0]]
if missing:
    sys.exit(f"columns missing from the new file: {missing}")
added = [c for c in new[0] if c not in cols]
bad = [(i, c) for i, (a, b) in enumerate(zip(old, new)) for c in cols if a[c] != b[c]]
print(f"{len(old)} rows; {len(bad)} cells differ in the {len(cols)} old columns; new columns: {added}")
for i, c in bad[:10]:
    print(f"  row {i} {c}: {old[i][c]} -> {new[i][c]}")
sys.exit(1 if bad else 0)
