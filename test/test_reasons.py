"""Every rejection reason the code can give is in the one table (errors.REASONS), and the
README's table of reasons is that table, code for code and meaning for meaning."""

import re
from pathlib import Path

from trajectory_server.errors import REASONS

ROOT = Path(__file__).resolve().parents[1]
# A reason is given as GoalRejected("code", ...), reason="code", or a `_limit` built from a kind.
RAISED = re.compile(r'GoalRejected\(\s*"([a-z_]+)"|reason="([a-z_]+)"')
BUILT = re.compile(r'f"\{(?:kind|quantity)\}_limit"|f"\{field_name\}_length"')


def test_every_reason_in_the_source_is_in_the_table():
    used = set()
    for path in (ROOT / "trajectory_server").rglob("*.py"):
        text = path.read_text()
        used.update(a or b for a, b in RAISED.findall(text))
        if BUILT.search(text):
            used.update({"velocity_limit", "acceleration_limit", "velocities_length",
                         "accelerations_length"} & set(REASONS))
    assert used, "the pattern found no reasons: it is out of date"
    assert used <= set(REASONS), sorted(used - set(REASONS))
    built = {m.group(0) for p in (ROOT / "trajectory_server").rglob("*.py")
             for m in re.finditer(r'(?:reason=|GoalRejected\()\s*f"\{\w+\}\w*"', p.read_text())}
    assert built <= {'GoalRejected(f"{field_name}_length"', 'GoalRejected(f"{kind}_limit"',
                     'reason=f"{quantity}_limit"'}, built


def test_the_readme_lists_exactly_the_table():
    text = (ROOT / "README.md").read_text()
    section = text.split("### Rejection reasons", 1)[1].split("\n#", 1)[0]
    rows = re.findall(r"^\| `([a-z_]+)` \| (.+?) \|$", section, re.MULTILINE)
    assert dict(rows) == REASONS
    assert [code for code, _ in rows] == list(REASONS)
