#!/usr/bin/env python3
"""Derives cmar's placement tables from the Housekeep human annotations.

Input: housekeep_placements.json (Housekeep, Kant et al., ECCV 2022, MIT License,
Copyright (c) 2022 Yash Kant and Others): for 269 objects x 128 room|receptacle pairs,
how many of 10 annotators ranked the pair a correct placement.

Output (tab-separated, one object per row, one column per room|receptacle):
  placements.tsv  the knowledge table the embedded reasoner uses (train objects);
  heldout.tsv     the held-out objects, read only by `cmar bench commonsense`.
Held out: every fifth object in the file's (alphabetical) order, index % 5 == 4.
Usage: python3 data/housekeep/derive.py PATH/housekeep_placements.json
"""
import json
import pathlib
import sys

src = json.load(open(sys.argv[1]))
out = pathlib.Path(__file__).parent
header = (
    "# Derived from Housekeep (Kant et al., ECCV 2022), MIT License, "
    "Copyright (c) 2022 Yash Kant and Others.\n"
    f"# Cells: annotators (of {src['annotators']}) who ranked room|receptacle a correct "
    "place for the object. Made by data/housekeep/derive.py.\n"
)
cols = "object\t" + "\t".join(src["room_receptacles"]) + "\n"
rows = {"placements.tsv": [], "heldout.tsv": []}
for i, (obj, votes) in enumerate(zip(src["objects"], src["correct_votes"])):
    assert len(votes) == len(src["room_receptacles"])
    name = "heldout.tsv" if i % 5 == 4 else "placements.tsv"
    rows[name].append(obj + "\t" + "\t".join(str(v) for v in votes) + "\n")
for name, lines in rows.items():
    (out / name).write_text(header + f"annotators\t{src['annotators']}\n" + cols + "".join(lines))
    print(name, len(lines), "objects")
