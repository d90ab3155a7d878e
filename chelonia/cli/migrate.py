"""`chelonia migrate`: bring an older ledger to this chelonia's schema, on purpose.

Commands that only read never migrate (they read an older ledger as it is); one that writes migrates
first, saying so. This command does only that: it keeps a copy of the old ledger beside it,
`chelonia.sqlite.schema-N.bak`, and says what it did."""

from __future__ import annotations

import sqlite3

from chelonia.cli.common import JSON, home_to_write, read_ledger
from chelonia.cli.output import console, print_json
from chelonia.errors import UserError
from chelonia.store.ledger import DB_NAME, SCHEMA, Ledger


def migrate_cmd(json_out: bool = JSON) -> None:
    """Migrate the home's ledger to this chelonia's schema (a copy of the old one is kept)."""
    home = home_to_write()
    if not (home / DB_NAME).exists():
        raise UserError(f"--home {home}: no ledger there ({DB_NAME}); nothing to migrate")
    with read_ledger() as led:
        before = led.schema
    try:
        Ledger(home).close()
    except sqlite3.DatabaseError as e:  # Ledger turns these into UserError; anything else is the disk's
        raise UserError(f"ledger {home / DB_NAME}: {e}") from None
    backup = home / f"{DB_NAME}.schema-{before}.bak"
    out = {
        "ledger": str(home / DB_NAME),
        "from": before,
        "to": SCHEMA,
        "backup": str(backup) if before < SCHEMA else None,
    }
    if json_out:
        print_json(out)
    elif before < SCHEMA:
        console.print(f"ledger {out['ledger']}: schema {before} -> {SCHEMA}; the old one is kept as {backup}")
    else:
        console.print(f"ledger {out['ledger']}: already at schema {SCHEMA}; nothing to do", highlight=False)
