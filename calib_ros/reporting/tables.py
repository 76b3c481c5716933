# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""Plain-text tables, as the command line and the demo print them."""


def format_table(headers, rows) -> str:
    """Format a plain-text table: one header line, a rule, the rows; numbers to 2 decimals."""
    cells = [[f'{value:.2f}' if isinstance(value, float) else str(value) for value in row]
             for row in rows]
    widths = [max(len(str(h)), *(len(row[i]) for row in cells)) for i, h in enumerate(headers)]
    lines = ['  '.join(str(h).rjust(w) if i else str(h).ljust(w)
                       for i, (h, w) in enumerate(zip(headers, widths)))]
    lines.append('  '.join('-' * w for w in widths))
    for row in cells:
        lines.append('  '.join(c.rjust(w) if i else c.ljust(w)
                               for i, (c, w) in enumerate(zip(row, widths))))
    return '\n'.join(lines)
