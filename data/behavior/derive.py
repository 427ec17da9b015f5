#!/usr/bin/env python3
"""Derives a placement table from the BEHAVIOR-1K activity definitions.

Input: the source archive of the PyPI package bddl==3.6.0 (BEHAVIOR-1K, Li et al., CoRL
2022, MIT License, Copyright (c) 2021 Stanford Vision and Learning Lab), or its extracted
directory: one bddl/activity_definitions/<activity>/problem0.bddl per activity.

From each activity's (:init ...) section it reads the ground atoms (inside A B), (ontop A B)
and (inroom B ROOM); negated atoms, under, nextto and the rest are ignored. Instances such
as apple.n.01_1 are named by the synset's lemma (apple). An object is placed in ROOM|B when
the receptacle instance B, or the first of its inside/ontop parents that has one, is inroom
ROOM. Receptacles that are floors (also the garden's lawn and driveway), walls, ceilings or
the agent are skipped. Count = number of activities that place the object there.

The counts are then written in Housekeep's columns: columns.tsv maps each BEHAVIOR room
and receptacle name of the columns seen in at least MIN_ACTIVITIES activities to Housekeep
room / receptacle names (a list: to each; `-`: none). A count for BEHAVIOR room|receptacle
is added to every mapped Housekeep room|receptacle column that Housekeep's header has; counts
whose room or receptacle maps to `-`, or whose mapped pairs are all missing from the header
(even if the receptacle exists under other rooms), are dropped. Rows are renamed to cmar's
object names by ALIASES; rows in SHADOWED are dropped. Only objects that are neither a row of
data/housekeep/placements.tsv nor of data/housekeep/heldout.tsv are kept, and a row whose
alias names such an object is dropped (the same object under another name would repeat
Housekeep's knowledge, or leak a held-out object's), so the rows can be appended to
Housekeep's table and held-out evaluation stays honest.

Output placements.tsv, in the format of data/housekeep/placements.tsv with exactly its header
line (`object` and Housekeep's columns, in its order): one row per object, cells
round(10 * count / the row's largest count), at least 1 where count > 0; objects left with
no cell are dropped. Rows are sorted.
With --raw OUT, the table in BEHAVIOR's own columns (one per room|receptacle seen in at least
MIN_ACTIVITIES activities, all objects, BEHAVIOR names) is written to OUT as well.
Usage: python3 data/behavior/derive.py PATH/bddl-3.6.0.tar.gz (or .zip, or a directory)
       [--raw OUT]
"""
import collections
import pathlib
import re
import sys
import tarfile
import zipfile

MIN_ACTIVITIES = 2
SKIP = {"floor", "lawn", "driveway", "wall", "ceiling", "agent"}
SCALE = 10
HERE = pathlib.Path(__file__).parent
HOUSEKEEP = HERE.parent / "housekeep"
# BEHAVIOR row -> cmar object name, only where both name the same thing. tablespoon is the
# eating spoon as tablefork is the fork; beefsteak_tomato is BEHAVIOR's ordinary whole
# tomato. Not sour_bread -> bread: a particular bread, and bread_slice competes for it.
# videodisk (a DVD) -> cd: the same disc, stored alike.
ALIASES = {
    "beefsteak_tomato": "tomato",
    "liquid_soap__bottle": "soap_bottle",
    "packing_box": "box",
    "rag": "cloth",
    "sponge": "dish_sponge",
    "table_knife": "butter_knife",
    "tablefork": "fork",
    "tablespoon": "spoon",
    "toilet_tissue": "toilet_paper",
    "videodisk": "cd",
}
# BEHAVIOR rows dropped because an exact row name wins over cmar's own spelling aliases
# (plugins/commonsense/src/normalize.rs OBJECTS), which already send these names to Housekeep
# rows: bottle -> water_bottle, coffee_maker -> coffeemaker, frying_pan -> pan, toothbrush ->
# toothbrush_pack, pot -> dutch_oven. BEHAVIOR's pot is moreover pot.n.04, a flowerpot.
SHADOWED = {"bottle", "coffee_maker", "frying_pan", "pot", "toothbrush"}


def problems(path):
    """Yields (activity, text) for every activity_definitions/<activity>/problem0.bddl."""
    pat = re.compile(r"activity_definitions/([^/]+)/problem0\.bddl$")
    p = pathlib.Path(path)
    if p.is_dir():
        files = ((str(f), f.read_text) for f in p.rglob("problem0.bddl"))
    elif zipfile.is_zipfile(p):
        z = zipfile.ZipFile(p)
        files = ((n, lambda n=n: z.read(n).decode()) for n in z.namelist())
    else:
        t = tarfile.open(p)
        files = ((m.name, lambda m=m: t.extractfile(m).read().decode()) for m in t if m.isfile())
    for name, read in sorted(files, key=lambda f: f[0]):
        m = pat.search(name.replace("\\", "/"))
        if m:
            yield m[1], read()


def init_atoms(text):
    """The positive ground atoms of the (:init ...) section, as token lists."""
    body = text[text.index("(:init") + len("(:init"):]
    stack, atoms = [[]], []
    for tok in re.findall(r"[()]|[^\s()]+", body):
        if tok == "(":
            stack.append([])
        elif tok == ")":
            if len(stack) == 1:  # the section's closing paren
                break
            atom = stack.pop()
            stack[-1].append(atom)
            if len(stack) == 1:
                atoms.append(atom)
        else:
            stack[-1].append(tok)
    return [a for a in atoms if a and all(isinstance(t, str) for t in a)]


def name(instance):
    """apple.n.01_1 -> apple"""
    return instance.split(".")[0].lower()


def placements(text):
    """The set of (object, room, receptacle) names one activity's initial state holds."""
    on, parent, room = [], {}, {}
    for pred, *args in init_atoms(text):
        if pred in ("inside", "ontop") and len(args) == 2:
            on.append(args)
            parent.setdefault(args[0], args[1])
        elif pred == "inroom" and len(args) == 2:
            room[args[0]] = args[1]
    found = set()
    for obj, rec in on:
        if name(obj) in SKIP or name(rec) in SKIP:
            continue
        r, seen = rec, set()
        while r not in room and r in parent and r not in seen:
            seen.add(r)
            r = parent[r]
        if r in room:
            found.add((name(obj), room[r], name(rec)))
    return found


counts = collections.defaultdict(collections.Counter)  # object -> room|receptacle -> n
col_activities = collections.Counter()  # room|receptacle -> n
activities = 0
for _, text in problems(sys.argv[1]):
    activities += 1
    found = placements(text)
    for obj, room, rec in found:
        counts[obj][f"{room}|{rec}"] += 1
    col_activities.update({f"{room}|{rec}" for _, room, rec in found})
cols = sorted(c for c, n in col_activities.items() if n >= MIN_ACTIVITIES)
assert all("\t" not in c and c.count("|") == 1 for c in cols)


def table_lines(rows, width):
    """Scaled `object\tcells` lines of {object: counts}, all-zero rows dropped, sorted."""
    lines = []
    for obj in sorted(rows):
        row = rows[obj]
        assert len(row) == width and "\t" not in obj and "|" not in obj
        top = max(row)
        if top == 0:
            continue
        cells = [max(1, round(SCALE * n / top)) if n else 0 for n in row]
        lines.append(obj + "\t" + "\t".join(map(str, cells)) + "\n")
    return lines


def housekeep(path):
    """(header line, row names) of a Housekeep table."""
    header, names = None, set()
    for line in path.read_text().splitlines():
        if line.startswith("#") or not line.strip() or line.startswith("annotators\t"):
            continue
        if header is None:
            header = line
        else:
            names.add(line.split("\t")[0])
    return header, names


def mapping(path):
    """{"room": {name: [names]}, "receptacle": {...}} from columns.tsv."""
    m = {"room": {}, "receptacle": {}}
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if line.startswith("#") or not line.strip():
            continue
        section, src, dst = line.split("\t")
        assert src not in m[section], f"columns.tsv:{n}: {src} mapped twice"
        m[section][src] = [] if dst == "-" else dst.split(",")
    return m


attribution = (
    "# Derived from BEHAVIOR-1K (Li et al., \"BEHAVIOR-1K: A Benchmark for Embodied AI with "
    "1,000 Everyday Activities and Realistic Simulation\", CoRL 2022), activity definitions "
    "of bddl 3.6.0, MIT License, Copyright (c) 2021 Stanford Vision and Learning Lab.\n"
)
cells_note = (
    f"of {SCALE}, how often the {activities} activities' initial states put the object "
    "inside/ontop room|receptacle, relative to the object's most frequent place "
    f"(round(10 * count / row max), >= 1 if count > 0)"
)

if "--raw" in sys.argv[2:]:
    raw = pathlib.Path(sys.argv[sys.argv.index("--raw") + 1])
    lines = table_lines({o: [counts[o][c] for c in cols] for o in counts}, len(cols))
    raw.write_text(
        attribution
        + f"# Cells: {cells_note}; BEHAVIOR's columns seen in >= {MIN_ACTIVITIES} activities, "
        "objects with none dropped. Made by data/behavior/derive.py --raw.\n"
        + f"annotators\t{SCALE}\nobject\t" + "\t".join(cols) + "\n" + "".join(lines)
    )
    print(raw, len(lines), "objects,", len(cols), "BEHAVIOR columns")

# Housekeep's columns.
header, train = housekeep(HOUSEKEEP / "placements.tsv")
held_header, held = housekeep(HOUSEKEEP / "heldout.tsv")
assert header == held_header and header.startswith("object\t")
hk_cols = header.split("\t")[1:]
hk_index = {c: i for i, c in enumerate(hk_cols)}
hk_rooms = {c.split("|")[0] for c in hk_cols}
hk_recs = {c.split("|")[1] for c in hk_cols}
m = mapping(HERE / "columns.tsv")
for section, known in (("room", hk_rooms), ("receptacle", hk_recs)):
    for src, dst in m[section].items():
        assert set(dst) <= known, f"columns.tsv: {src} -> {dst}: not Housekeep {section}s"
targets = {}  # BEHAVIOR column -> Housekeep column indices
for c in cols:
    room, rec = c.split("|")
    assert room in m["room"] and rec in m["receptacle"], f"columns.tsv lacks a name of {c}"
    targets[c] = [
        hk_index[f"{r}|{x}"]
        for r in m["room"][room]
        for x in m["receptacle"][rec]
        if f"{r}|{x}" in hk_index
    ]
taken = train | held
rows = {}
for obj in counts:
    new = ALIASES.get(obj, obj)
    if obj in taken or new in taken or obj in SHADOWED:
        continue
    assert new == obj or new not in counts, f"alias {obj} -> {new}: both are rows"
    row = [0] * len(hk_cols)
    for c in cols:
        for i in targets[c]:
            row[i] += counts[obj][c]
    rows[new] = row
lines = table_lines(rows, len(hk_cols))
kept = [c for c in cols if targets[c]]
text = (
    attribution
    + f"# Cells: {cells_note}. Columns are Housekeep's (data/housekeep/placements.tsv), "
    "BEHAVIOR's room and receptacle names mapped by data/behavior/columns.tsv, counts summed "
    f"(from the {len(kept)} of {len(cols)} BEHAVIOR columns seen in >= {MIN_ACTIVITIES} "
    "activities that map to one; the rest dropped). Rows: only objects that are not in "
    "data/housekeep/placements.tsv or heldout.tsv (nor, by cmar's aliases, the same object), "
    "some renamed to cmar's names; objects with no cell dropped. Made by data/behavior/derive.py.\n"
    + f"annotators\t{SCALE}\n" + header + "\n" + "".join(lines)
)
(HERE / "placements.tsv").write_text(text)
print(activities, "activities,", len(lines), "objects,", len(hk_cols), "Housekeep columns from",
      len(kept), "of", len(cols), "BEHAVIOR columns")
