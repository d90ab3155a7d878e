"""One line for an option value the command line cannot read as its type (`--iterations abc`): the
option, the value as given and what it must be, worded like the checks of values it can read."""

from __future__ import annotations

from chelonia.jobs.codesign import BUDGET
from chelonia.jobs.loop import LIMITS
from chelonia.model.params import section_fields
from chelonia.model.spec import SECTIONS

BODY_WIDTH = next(meta for name, meta, _ in section_fields(SECTIONS["body"]) if name == "width_mm")
RANGES = {
    **{option: f"an integer in [{lo}, {hi}]" for option, (lo, hi) in LIMITS.items()},
    "--budget": f"an integer in [{BUDGET[0]}, {BUDGET[1]}]",
    "--body-width": f"a number {BODY_WIDTH.range_text()} ({BODY_WIDTH.unit})",
}


def given_value(args: list[str], options: list[str]) -> str | None:
    """The value given last to any of `options` in `args` (`--opt VALUE` or `--opt=VALUE`)."""
    value = None
    for i, a in enumerate(args):
        if a in options and i + 1 < len(args):
            value = args[i + 1]
        elif a.startswith(tuple(f"{o}=" for o in options)):
            value = a.split("=", 1)[1]
    return value


def unreadable_value_line(error: Exception, args: list[str]) -> str | None:
    """`--iterations = 'abc': must be an integer in [1, 10000]` for click's refusal of a value that is not
    a number; None for any other error."""
    param = getattr(error, "param", None)
    options = list(getattr(param, "opts", None) or [])
    message = getattr(error, "message", "")
    if type(error).__name__ != "BadParameter" or not options:
        return None
    value = given_value(args, options)
    option = next((o for o in options if o in RANGES), options[0])
    wanted = RANGES.get(option) or (
        "an integer" if "integer" in message else "a number" if "number" in message else None
    )
    if value is None or wanted is None:
        return None
    return f"{option} = {value!r}: must be {wanted}"
