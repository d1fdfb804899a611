"""Every Python example of README.md and of the docs pages runs as written and prints what the
text says.

The house rule: an example in the README or the docs that does not run, or whose result is not
the number its text quotes, fails here.

Conventions
-----------
Pages
    README.md and every ``docs/*.md`` page. A page's ```python blocks run in order in one
    namespace (a block may use what an earlier block of the same page defined), as one script
    in a fresh ``python`` process, inside ``if __name__ == "__main__":`` (so Dask's spawned
    workers can import it), with the working directory a temporary folder holding a symlink
    ``problems`` to the repository's ``problems/``: relative paths such as
    ``problems/dietl_garcia_2008.toml`` work, and what an example writes (``out/``,
    ``results/``, figures) lands in the temporary folder. Other fenced blocks (```bash,
    tables) are not run.
Not-run blocks
    A ```python block whose preceding non-blank line is an HTML comment
    ``<!-- not run: REASON -->`` is not executed (MyST renders nothing for the comment). Each
    such block is listed by ``test_not_run_block`` as a skipped test with its page, line and
    reason, so ``pytest -ra`` shows every example that is not checked and why. A marker must
    say why (an empty reason fails) and must stand right before a ```python block.
Quoted values
    A line of a run block that is one expression and carries a trailing comment whose text
    *starts with a value* is checked: ``orb.period  # 6.66328685932...``,
    ``tr.floquet.multipliers  # 1.978, 0.766 ± 0.367i, 0.0148: one unstable mode``,
    ``tr.mean_airspeed, tr.valid  # 6.73 m/s, True (inside …)``. The quote is the comment up
    to the first ``": "``, ``" ("``, ``";"`` or run of two spaces; brackets are ignored; it is
    a comma-separated list of items, each a number (``1.978``, ``-0.563``, ``8.597e-04``),
    a complex pair ``a ± bi`` (two values, a ± i·b, matched to a conjugate pair), ``True``,
    ``False`` or ``None``, a number optionally followed by a unit (``m/s``, ``s``, ``°``).
    The expression's value is flattened (tuples, lists, dict values, arrays, in order) and
    must have as many entries as the quote, each equal to its item to the digits quoted: a
    plain number is the value *rounded* to its last digit (|v − q| ≤ ½ unit of that digit), a
    number ending in ``...`` is the value *truncated* there (its digits are all correct). A
    comment in words (``# exponents, doubling time …``, ``# Branch(…)``) is not checked; a
    comment that starts with a digit, a sign or ``[`` but does not parse as a quote fails, so
    a mistyped quote cannot pass unchecked.
"""

from __future__ import annotations

import ast
import json
import os
import re
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = ["README.md", *sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "docs").glob("*.md"))]
TIMEOUT = 300  # s per page (the README takes about 15 s here)

MARKER = re.compile(r"^<!--\s*not run:(.*?)-->\s*$")
FENCE = re.compile(r"^```python\s*$")


@dataclass(frozen=True)
class Block:
    page: str
    line: int  # 1-based line of the first code line
    code: str
    not_run: str | None  # the marker's reason, None for a block that runs


def blocks(page: str) -> list[Block]:
    """The ```python blocks of a page, with their not-run markers."""
    lines = (ROOT / page).read_text(encoding="utf-8").splitlines()
    out, i = [], 0
    while i < len(lines):
        if FENCE.match(lines[i]):
            j = i + 1
            while j < len(lines) and lines[j].strip() != "```":
                j += 1
            k = i - 1
            while k >= 0 and not lines[k].strip():
                k -= 1
            m = MARKER.match(lines[k].strip()) if k >= 0 else None
            reason = m.group(1).strip() if m else None
            out.append(Block(page, i + 2, "\n".join(lines[i + 1:j]) + "\n", reason))
            i = j
        i += 1
    return out


def markers(page: str) -> list[int]:
    """Lines (1-based) of the page's not-run markers."""
    lines = (ROOT / page).read_text(encoding="utf-8").splitlines()
    return [n + 1 for n, s in enumerate(lines) if MARKER.match(s.strip())]


# ---------------------------------------------------------------------------- quoted values

_NUM = r"[+\-−]?(?:\d+\.?\d*|\.\d+)(?:[eE][+\-−]?\d+)?(?:\.\.\.)?"
_UNIT = r"(?:\s*(?:°|%|[A-Za-zµ]+(?:/[A-Za-z]+)?))?"
_ITEM = re.compile(rf"^(?P<re>{_NUM})(?:\s*±\s*(?P<im>{_NUM})i)?{_UNIT}$")


@dataclass(frozen=True)
class Number:
    text: str  # as quoted, "..." included

    @property
    def truncated(self) -> bool:
        return self.text.endswith("...")

    @property
    def value(self) -> float:
        return float(self.text.removesuffix("...").replace("−", "-"))

    @property
    def unit(self) -> float:
        """One unit of the last quoted digit."""
        s = self.text.removesuffix("...").replace("−", "-").lstrip("+-")
        mant, _, exp = s.lower().partition("e")
        decimals = len(mant.partition(".")[2])
        return 10.0 ** (-decimals + (int(exp) if exp else 0))

    def matches(self, v: float) -> bool:
        q, u = self.value, self.unit
        slack = 1e-9 * u
        if self.truncated:  # the digits shown are the value's own digits
            return (q - slack <= v < q + u + slack) if q >= 0 else (q - u - slack < v <= q + slack)
        return abs(v - q) <= 0.5 * u + slack


def quote_of(comment: str) -> str | None:
    """The quoted values of a trailing comment (text after '#'), None for a comment in words."""
    text = comment.strip()
    if not text or not (text[0].isdigit() or text[0] in "+-−.[" or
                        re.match(r"(True|False|None)\b", text)):
        return None
    return re.split(r": |\s\(|;|\s{2,}", text, maxsplit=1)[0].strip()


def parse_quote(quote: str) -> list:
    """Items of a quote: Number, (Number, Number) for a ± pair, or True/False/None."""
    items = []
    for raw in quote.replace("[", "").replace("]", "").split(","):
        s = raw.strip()
        if s in ("True", "False", "None"):
            items.append({"True": True, "False": False, "None": None}[s])
            continue
        m = _ITEM.match(s)
        if not m:
            raise ValueError(f"not a quoted value: {s!r} in {quote!r}")
        if m.group("im"):
            items.append((Number(m.group("re")), Number(m.group("im"))))
        else:
            items.append(Number(m.group("re")))
    return items


def compare(quote: str, values: list) -> str | None:
    """None when the flattened values are the quote; else what differs."""
    items = parse_quote(quote)
    expected = sum(2 if isinstance(it, tuple) else 1 for it in items)
    if len(values) != expected:
        return f"{len(values)} values {values} for the {expected} quoted"
    k = 0
    for it in items:
        if isinstance(it, tuple):
            pair = [complex(*v) for v in values[k:k + 2] if isinstance(v, list)]
            k += 2
            if len(pair) != 2 or not all(it[0].matches(z.real) and it[1].matches(abs(z.imag))
                                         for z in pair) or pair[0].imag * pair[1].imag > 0:
                return f"{values[k - 2:k]} is not {it[0].text} ± {it[1].text}i"
            continue
        v = values[k]
        k += 1
        if it is None or isinstance(it, bool):
            if v != it:
                return f"{v!r} is not {it!r}"
            continue
        if not isinstance(v, list):
            return f"{v!r} is not the number {it.text}"
        z = complex(*v)
        if not it.matches(z.real) or abs(z.imag) > 0.5 * it.unit:
            return f"{z if z.imag else z.real!r} is not {it.text}"
    return None


def checked_lines(block: Block) -> dict[int, tuple[str, str]]:
    """{line in page: (expression, quote)} of the block's lines with a quoted value."""
    out = {}
    for n, line in enumerate(block.code.splitlines()):
        if "#" not in line:
            continue
        try:  # the line alone must be an expression (a '#' inside a string is not a comment)
            tokens = ast.parse(line.strip())
        except SyntaxError:
            continue
        code, _, comment = line.partition("#")
        if not code.strip():
            continue
        quote = quote_of(comment)
        if quote is None:
            continue
        where = f"{block.page}:{block.line + n}"
        if len(tokens.body) != 1 or not isinstance(tokens.body[0], ast.Expr):
            raise AssertionError(f"{where}: a quoted value on a line that is not one expression")
        parse_quote(quote)  # a malformed quote fails here
        out[block.line + n] = (code.strip(), quote)
    return out


# ---------------------------------------------------------------------------- the script

RUNNER = '''\
import json, sys

def _flat(v):
    import numpy as np
    if v is None or isinstance(v, (bool, np.bool_)):
        return [None if v is None else bool(v)]
    if isinstance(v, str):
        return [v]
    if isinstance(v, dict):
        return [y for x in v.values() for y in _flat(x)]
    if isinstance(v, (tuple, list)):
        return [y for x in v for y in _flat(x)]
    a = np.asarray(v)
    if a.dtype.kind in "biufc":
        return [[float(np.real(z)), float(np.imag(z))] for z in a.ravel()]
    return [repr(v)]

_SEEN = {}

def _quoted(where, value):
    _SEEN[where] = _flat(value)
    return value

if __name__ == "__main__":
    pages = json.loads(sys.argv[1])
    ns = {"__name__": "__main__", "_quoted": _quoted}
    try:
        for page, line, code in pages:
            exec(compile("\\n" * (line - 1) + code, page, "exec"), ns)
    finally:
        with open("quoted.json", "w", encoding="utf-8") as f:
            json.dump(_SEEN, f)
'''


def instrumented(block: Block) -> str:
    """The block's code, each checked line wrapped in ``_quoted("page:line", expr)``."""
    checks = checked_lines(block)
    lines = block.code.splitlines()
    for at, (expr, _) in checks.items():
        n = at - block.line
        indent = lines[n][: len(lines[n]) - len(lines[n].lstrip())]
        lines[n] = f'{indent}_quoted("{block.page}:{at}", ({expr}))'
    return "\n".join(lines) + "\n"


def run_page(page: str, tmp_path: Path) -> tuple[dict, dict]:
    """Run a page's blocks; return ({where: quote}, {where: flattened value})."""
    todo = [b for b in blocks(page) if b.not_run is None]
    quotes = {f"{page}:{k}": q for b in todo for k, (_, q) in checked_lines(b).items()}
    (tmp_path / "problems").symlink_to(ROOT / "problems", target_is_directory=True)
    script = tmp_path / "examples_of_page.py"
    script.write_text(RUNNER, encoding="utf-8")
    payload = json.dumps([[b.page, b.line, instrumented(b)] for b in todo])
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=os.pathsep.join(
        [str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    t = time.perf_counter()
    run = subprocess.run([sys.executable, script.name, payload], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=TIMEOUT)
    took = time.perf_counter() - t
    assert run.returncode == 0, (f"the examples of {page} failed ({took:.1f} s):\n"
                                 f"{run.stdout[-3000:]}\n{run.stderr[-6000:]}")
    seen = json.loads((tmp_path / "quoted.json").read_text(encoding="utf-8"))
    return quotes, seen


# ---------------------------------------------------------------------------- the tests

RUN = [p for p in PAGES if any(b.not_run is None for b in blocks(p))]
NOT_RUN = [b for p in PAGES for b in blocks(p) if b.not_run is not None]


@pytest.mark.parametrize("page", RUN)
def test_examples_of_page(page, tmp_path):
    quotes, seen = run_page(page, tmp_path)
    wrong = []
    for where, quote in quotes.items():
        if where not in seen:
            wrong.append(f"{where}: never evaluated")
            continue
        diff = compare(quote, seen[where])
        if diff:
            wrong.append(f"{where}: quotes {quote!r}, computes {diff}")
    assert not wrong, "\n".join(wrong)


@pytest.mark.parametrize("block", NOT_RUN, ids=[f"{b.page}:{b.line}" for b in NOT_RUN])
def test_not_run_block(block):
    assert block.not_run, f"{block.page}:{block.line}: a not-run marker must give its reason"
    pytest.skip(f"{block.page}:{block.line} not run: {block.not_run}")


def test_markers_stand_before_python_blocks():
    for page in PAGES:
        before = {b.line - 1 for b in blocks(page) if b.not_run is not None}
        lines = (ROOT / page).read_text(encoding="utf-8").splitlines()
        for at in markers(page):
            k = at  # the next non-blank line must open the block the marker names
            while k < len(lines) and not lines[k].strip():
                k += 1
            assert k + 1 in before, f"{page}:{at}: a not-run marker not followed by ```python"


def test_readme_examples_are_checked():
    # The README's two blocks run (none is marked) and quote the numbers the test checks.
    readme = blocks("README.md")
    assert len(readme) == 2 and all(b.not_run is None for b in readme)
    assert sum(len(checked_lines(b)) for b in readme) >= 5


def test_quote_convention():
    assert quote_of(" 6.66328685932...  (literature: 6.663286859323130)") == "6.66328685932..."
    assert quote_of(" 1.978, 0.766 ± 0.367i, 0.0148: one unstable mode") == \
        "1.978, 0.766 ± 0.367i, 0.0148"
    assert quote_of(" 6.73 m/s, True (inside the envelope)") == "6.73 m/s, True"
    assert quote_of(" exponents, doubling time") is None
    assert quote_of(" Branch(bound, 42 points)") is None
    assert compare("6.6632868593...", [[6.6632868593327, 0.0]]) is None
    assert compare("6.663286859333...", [[6.6632868593327, 0.0]]) is not None  # truncated
    assert compare("6.663286859333", [[6.6632868593327, 0.0]]) is None  # rounded
    assert compare("[1.0, 8.597e-04]", [[1.0, 0.0], [8.59695e-4, 0.0]]) is None
    assert compare("[1.0, 8.596e-04]", [[1.0, 0.0], [8.59695e-4, 0.0]]) is not None
    mu = [[1.978107, 0], [0.765963, 0.366727], [0.765963, -0.366727], [0.0148365, 0]]
    assert compare("1.978, 0.766 ± 0.367i, 0.0148", mu) is None
    assert compare("1.978, 0.766 ± 0.366i, 0.0148", mu) is not None
    assert compare("1.978, 0.766, 0.0148", mu) is not None  # a count that differs
    assert compare("6.73 m/s, True", [[6.7302, 0.0], True]) is None
    assert compare("6.73 m/s, True", [[6.7302, 0.0], False]) is not None
    assert compare("-0.563", [[-0.56307, 0.0]]) is None
    assert compare("−0.56...", [[-0.5699, 0.0]]) is None
    with pytest.raises(ValueError):
        parse_quote("1.97 8")
