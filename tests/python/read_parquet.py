"""Reads every Parquet file `daq export --format parquet` wrote into DIR, with
pyarrow, as a researcher's notebook would. Prints one JSON object: per file its row
count, its column names, and the first and last value of every numeric column.
Usage: read_parquet.py DIR
"""
import json
import pathlib
import sys

import pyarrow.parquet as pq

out = {}
for f in sorted(pathlib.Path(sys.argv[1]).glob("*.parquet")):
    table = pq.read_table(f)
    cols = {}
    for name in table.column_names:
        col = table.column(name).to_pylist()
        if col and all(isinstance(v, (int, float)) or v is None for v in col):
            cols[name] = [col[0], col[-1]]
    out[f.stem] = {"rows": table.num_rows, "columns": table.column_names, "ends": cols}
print(json.dumps(out))
