"""Counterbalanced condition orders: Latin-square checks and Williams designs.

The paper presents the five conditions to each subject in the order of a Latin square
(its Table 3). For another number of subjects or conditions a balanced Latin square
(Williams design) is generated: every condition appears once per position and, for an even
number of conditions, immediately follows every other condition exactly once; for an odd
number the square and its mirror image together (2n rows) are balanced.
"""

from __future__ import annotations

from collections.abc import Sequence


def latin_square_problems(rows: Sequence[Sequence[str]], symbols: Sequence[str]) -> list[str]:
    """Say why `rows` is not a Latin square over `symbols` (empty list: it is one).

    Parameters
    ----------
    rows : sequence of sequences of str
        The square, one row per subject (or per row of the design).
    symbols : sequence of str
        The conditions the square must use, each exactly once per row and column.

    Returns
    -------
    list of str
        Human-readable problems, e.g. ``"row 2 repeats C1"``; empty when `rows` is a Latin square.
    """
    n = len(symbols)
    wanted = set(symbols)
    problems: list[str] = []
    if len(rows) != n:
        problems.append(f"has {len(rows)} rows, a Latin square over {n} conditions needs {n}")
    for i, row in enumerate(rows, start=1):
        if len(row) != n:
            problems.append(f"row {i} has {len(row)} entries, needs {n}")
        unknown = [s for s in row if s not in wanted]
        if unknown:
            problems.append(f"row {i} names unknown condition(s) {sorted(set(unknown))}")
        repeated = sorted({s for s in row if list(row).count(s) > 1})
        if repeated:
            problems.append(f"row {i} repeats {', '.join(repeated)}")
    if problems:
        return problems
    for j in range(n):
        column = [row[j] for row in rows]
        repeated = sorted({s for s in column if column.count(s) > 1})
        if repeated:
            problems.append(f"position {j + 1} has {', '.join(repeated)} more than once")
    return problems


def is_latin_square(rows: Sequence[Sequence[str]], symbols: Sequence[str]) -> bool:
    """True when every symbol appears exactly once in every row and every column."""
    return not latin_square_problems(rows, symbols)


def williams_design(conditions: Sequence[str]) -> list[list[str]]:
    """Balanced Latin square (Williams, 1949) over `conditions`.

    Row r is ``conditions[(r + s_j) mod n]`` with the zig-zag sequence
    s = 0, 1, n-1, 2, n-2, ...; for odd n the mirrored rows are appended.

    Parameters
    ----------
    conditions : sequence of str
        Condition names, n >= 1.

    Returns
    -------
    list of list of str
        n rows for even n, 2n rows for odd n (n = 1 gives one row).
    """
    n = len(conditions)
    if n == 0:
        raise ValueError("williams_design needs at least one condition")
    zigzag = [0]
    low, high = 1, n - 1
    for j in range(1, n):
        if j % 2 == 1:
            zigzag.append(low)
            low += 1
        else:
            zigzag.append(high)
            high -= 1
    rows = [[conditions[(r + s) % n] for s in zigzag] for r in range(n)]
    if n % 2 == 1 and n > 1:
        rows += [list(reversed(row)) for row in rows]
    return rows


def carryover_counts(rows: Sequence[Sequence[str]]) -> dict[tuple[str, str], int]:
    """How often condition b immediately follows condition a, over all rows."""
    counts: dict[tuple[str, str], int] = {}
    for row in rows:
        for a, b in zip(row[:-1], row[1:]):
            counts[(a, b)] = counts.get((a, b), 0) + 1
    return counts
