"""The published numbers of Naghizadeh & Cosker (CGI 2019), Table 1, for side-by-side columns.

These are the paper's values (MATLAB, Xeon 2.9 GHz; times in s/frame, averaged over 5-10 runs),
not results of this project.
"""

from __future__ import annotations

import pandas as pd

TABLE1 = pd.DataFrame(  # noqa: E501 (one paper row per line)
    [
        # name, kind, frames, joints/subject, Delaunay conn., Delaunay pre, DB conn., DB pre,
        # retarget WOS, retarget WS, total SRP-WOS, DB-WOS, SRP-WS, DB-WS
        ("high-five", "simple", 110, 34, 12.06, 0.065, 12, 0.111, 7.95, 0.30, 7.90, 8.06, 0.37, 0.41),  # noqa: E501
        ("handshake", "simple", 110, 34, 12.28, 0.066, 12, 0.112, 8.05, 0.36, 8.05, 8.15, 0.42, 0.47),  # noqa: E501
        ("kicking", "simple", 85, 25, 11.44, 0.046, 16, 0.079, 2.39, 0.24, 2.40, 2.46, 0.30, 0.32),
        ("dance", "complex", 250, 32, 11.87, 0.065, 16, 0.115, 31.27, 0.78, 31.32, 31.38, 0.84, 0.89),  # noqa: E501
        ("ogoshi", "complex", 255, 25, 11.59, 0.054, 12, 0.082, 15.92, 0.26, 15.93, 16.03, 0.32, 0.36),  # noqa: E501
    ],
    columns=[
        "name", "kind", "frames", "joints", "delaunay_connections", "delaunay_pre",
        "db_connections", "db_pre", "retarget_wos", "retarget_ws",
        "total_srp_wos", "total_db_wos", "total_srp_ws", "total_db_ws",
    ],
).set_index("name")  # fmt: skip


def paper_row(sequence: str, kind: str | None) -> tuple[str, pd.Series] | None:
    """The paper's row for a sequence: by name (``high_five`` -> high-five), else the mean of the
    paper's sequences of the same kind (labelled e.g. ``simple (mean)``); None if neither."""
    key = sequence.lower().replace("_", "-")
    if key in TABLE1.index:
        return key, TABLE1.loc[key]
    same = TABLE1[TABLE1["kind"] == kind]
    if len(same):
        return f"{kind} (mean)", same.drop(columns="kind").mean()
    return None
