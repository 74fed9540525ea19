"""The identify -> validate loop: the identified rig must agree better with the
archived position datasets than the documented rig. Reads two `validate --json`
outputs (documented, identified); for every file compares the position RMSE and the
mean fit of the pressure signals; exits 1 if the identified rig is worse on either.
Usage: compare-rigs.py DOCUMENTED.json IDENTIFIED.json
"""
import json
import sys


def scores(path):
    with open(path) as f:
        d = json.load(f)
    out = {}
    for r in d["files"]:
        s = r["signals"]
        pressures = [v["fit"] for k, v in s.items() if k.startswith("p_")]
        out[r["file"].split("/")[-1]] = (s["x"]["rmse"], s["x"]["fit"], sum(pressures) / len(pressures))
    return out


doc, ide = scores(sys.argv[1]), scores(sys.argv[2])
worse = []
print(f"{'file':24} {'rig':11} {'x RMSE mm':>10} {'x fit %':>8} {'mean p fit %':>13}")
for f in sorted(doc):
    for name, s in (("documented", doc[f]), ("identified", ide[f])):
        print(f"{f:24} {name:11} {s[0] * 1e3:10.3f} {s[1]:8.2f} {s[2]:13.2f}")
    if ide[f][0] > doc[f][0] or ide[f][2] < doc[f][2]:
        worse.append(f)
if worse:
    print("identified rig agrees worse than the documented one on:", ", ".join(worse))
    sys.exit(1)
print("identified rig agrees better on every position dataset")
