"""Regenerate the generated blocks of the documentation by rerunning their commands.

A generated block is Markdown between two marker lines::

    <!-- BEGIN generated: seatctl run --help -->
    ...whatever the command printed...
    <!-- END generated -->

The text after ``generated:`` is the command. It is split like a shell word list (no
shell is involved); a first word ``seatctl`` or ``python`` means the ``seatctl`` script and
the interpreter of the environment running this tool, so the figures come from the code in
this checkout. ``{out}`` in the command is replaced by a fresh temporary folder, and a
command ending in ``=> NAME`` contributes the file ``{out}/NAME`` it wrote instead of its
standard output (``seatctl compare --out {out} --no-plots => report.md``). Commands run
from the repository's root with ``COLUMNS=100``, so ``--help`` text wraps the same way on
every machine.

If the block's current body starts with a code fence (```` ```text ````), the output is put
inside that fence; otherwise it is Markdown, inserted as it is except that its headings are
moved two levels down, so a report's ``#`` title nests under the page's ``##`` sections.

Usage::

    python tools/refresh_docs.py                     # every block of README.md and docs/
    python tools/refresh_docs.py --match '--help'    # only blocks whose command has this
    python tools/refresh_docs.py --list              # print the blocks, run nothing
    python tools/refresh_docs.py --config-keys       # the config key table (a generator)

Exit codes: 0 done, 2 a malformed marker (the message names the file and line), 1 a command
that failed (its file is left as it was).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
import shlex
import subprocess
import sys
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
BEGIN = re.compile(r"^<!-- BEGIN generated: (?P<command>.+?) -->$")
END = "<!-- END generated -->"
FILE_ARROW = " => "
HEADING_SHIFT = 2
#: ``--help`` wraps to the terminal width; a fixed one keeps the blocks stable.
HELP_COLUMNS = "100"


class MarkerError(Exception):
    """A BEGIN without its END, an END without its BEGIN, or an empty command."""


class CommandError(Exception):
    """A block's command exited non-zero or did not write its file."""


@dataclass(frozen=True, slots=True)
class Block:
    """One generated block: its command and where its body lies in the file's lines."""

    command: str
    begin_line: int  # index of the BEGIN marker line
    end_line: int  # index of the END marker line

    def body(self, lines: Sequence[str]) -> list[str]:
        """The lines strictly between the two markers."""
        return list(lines[self.begin_line + 1 : self.end_line])


def find_blocks(text: str, where: str = "<text>") -> list[Block]:
    """Find every generated block of a Markdown text.

    Parameters
    ----------
    text
        The file's contents.
    where
        The file's name, for error messages.

    Returns
    -------
    list of Block
        In file order.

    Raises
    ------
    MarkerError
        On nested, unclosed or stray markers, naming ``where`` and the line.
    """
    blocks: list[Block] = []
    open_at: int | None = None
    command = ""
    for index, line in enumerate(text.splitlines()):
        stripped = line.strip()
        match = BEGIN.match(stripped)
        if match:
            if open_at is not None:
                raise MarkerError(
                    f"{where}:{index + 1}: BEGIN generated inside the block opened on line "
                    f"{open_at + 1}; close it first with '{END}'"
                )
            open_at, command = index, match.group("command").strip()
        elif stripped.startswith("<!-- BEGIN generated"):
            raise MarkerError(
                f"{where}:{index + 1}: malformed marker; expected '<!-- BEGIN generated: "
                "COMMAND -->'"
            )
        elif stripped == END:
            if open_at is None:
                raise MarkerError(f"{where}:{index + 1}: '{END}' without a BEGIN")
            blocks.append(Block(command, open_at, index))
            open_at = None
    if open_at is not None:
        raise MarkerError(f"{where}:{open_at + 1}: BEGIN generated is never closed by '{END}'")
    return blocks


def _argv(command: str, out_dir: Path) -> tuple[list[str], str | None]:
    text, _, out_file = command.partition(FILE_ARROW)
    words = shlex.split(text.replace("{out}", str(out_dir)))
    if not words:
        raise MarkerError(f"empty command in marker '{command}'")
    here = Path(sys.executable).parent
    if words[0] == "python":
        words[0] = sys.executable
    elif words[0] == "seatctl":
        script = here / "seatctl"
        words[0] = str(script) if script.exists() else "seatctl"
    return words, (out_file.strip() or None)


def run_command(command: str) -> str:
    """Run a block's command and return what it contributes.

    Parameters
    ----------
    command
        The marker's command (``CMD`` or ``CMD => FILE``).

    Returns
    -------
    str
        Its standard output, or the contents of ``FILE`` it wrote into ``{out}``.

    Raises
    ------
    CommandError
        When it exits non-zero or does not write ``FILE``.
    """
    with tempfile.TemporaryDirectory(prefix="refresh-docs-") as tmp:
        argv, out_file = _argv(command, Path(tmp))
        env = {**os.environ, "COLUMNS": HELP_COLUMNS}
        proc = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            tail = "\n".join(proc.stderr.strip().splitlines()[-5:])
            raise CommandError(f"'{command}' exited {proc.returncode}:\n{tail}")
        if out_file is None:
            return proc.stdout
        produced = Path(tmp) / out_file
        if not produced.is_file():
            raise CommandError(f"'{command}' wrote no {out_file}")
        return produced.read_text(encoding="utf-8")


def _shift_headings(lines: list[str]) -> list[str]:
    shifted, in_fence = [], False
    for line in lines:
        if line.startswith("```"):
            in_fence = not in_fence
        if not in_fence and re.match(r"#{1,4} ", line):
            line = "#" * HEADING_SHIFT + line
        shifted.append(line)
    return shifted


def render(old_body: Sequence[str], output: str) -> list[str]:
    """The new body of a block: ``output`` in the old body's fence, or shifted Markdown."""
    lines = output.rstrip("\n").splitlines()
    if old_body and old_body[0].startswith("```"):
        return [old_body[0], *lines, "```"]
    return _shift_headings(lines)


def refresh_text(text: str, where: str, match: str | None = None) -> tuple[str, int]:
    """Rerun the blocks of ``text`` (those whose command contains ``match``).

    Returns
    -------
    tuple of (str, int)
        The new text and how many blocks were rerun.
    """
    lines = text.splitlines()
    chosen = [b for b in find_blocks(text, where) if match is None or match in b.command]
    # Later blocks first, so earlier line indices stay valid while splicing.
    for block in reversed(chosen):
        body = render(block.body(lines), run_command(block.command))
        lines[block.begin_line + 1 : block.end_line] = body
    trailing = "\n" if text.endswith("\n") else ""
    return "\n".join(lines) + trailing, len(chosen)


def doc_files() -> list[Path]:
    """README.md and every Markdown file under docs/."""
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def _config_rows(section: Any, prefix: str) -> Iterator[tuple[str, Any, dict[str, Any]]]:
    for f in dataclasses.fields(section):
        value = getattr(section, f.name)
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            yield from _config_rows(value, key + ".")
        else:
            yield key, value, dict(f.metadata)


_UNITS = (
    ("_a_v", "A/V"),
    ("_a_s", "A/s"),
    ("_m_s2", "m/s²"),
    ("_ns_m", "N·s/m"),
    ("_n_m3", "N/m³"),
    ("_n_m2", "N/m²"),
    ("_n_m", "N/m"),
    ("_deg", "°"),
    ("_hz", "Hz"),
    ("_kg", "kg"),
    ("_s", "s"),
    ("_m", "m"),
    ("_a", "A"),
    ("_n", "N"),
    ("_v", "V"),
)


def _unit(key: str, meta: dict[str, Any]) -> str:
    name = key.rsplit(".", 1)[-1]
    if name in ("v_min", "v_max"):
        return "V"
    for suffix, unit in _UNITS:
        if name.endswith(suffix):
            return unit
    doc = meta.get("doc") or ""
    head = doc.split(",", 1)[0]
    # The damper's keys carry their unit at the start of their doc ("N s/m, ...").
    return head if "," in doc and len(head) <= 12 else ""


def _allowed(meta: dict[str, Any], value: Any) -> str:
    if meta.get("choices"):
        return ", ".join(meta["choices"])
    if isinstance(value, bool):
        return "true, false"
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is None and hi is None:
        return "any" if not isinstance(value, str) else "text"
    if hi is None:
        return f"{'>' if meta.get('lo_open') else '≥'} {lo:g}"
    lo_text = f"{lo:g}" if lo is not None else "−∞"
    return f"{lo_text}{' (excl.)' if meta.get('lo_open') else ''} … {hi:g}"


def _cell(text: Any) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def config_keys_markdown() -> str:
    """Every config key of the packaged default config as one Markdown table per section."""
    sys.path.insert(0, str(ROOT))
    from seatctl.config import load_config

    config = load_config()
    out: list[str] = []
    section = None
    for key, value, meta in _config_rows(config, ""):
        top = key.split(".")[0] if key.count(".") < 2 else ".".join(key.split(".")[:2])
        if top != section:
            section = top
            out += ["", f"`{section}`", "", "| key | default | unit | allowed | meaning |"]
            out += ["|---|---|---|---|---|"]
        default = "(empty)" if value == "" else repr(value) if isinstance(value, str) else value
        doc = meta.get("doc") or ""
        unit = _unit(key, meta)
        if unit and doc.startswith(unit + ","):
            doc = doc[len(unit) + 1 :].strip()
        out.append(
            f"| `{key}` | {_cell(default)} | {unit} | {_cell(_allowed(meta, value))} "
            f"| {_cell(doc)} |"
        )
    return "\n".join(out).strip() + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry; see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("files", nargs="*", type=Path, help="default: README.md and docs/**.md")
    parser.add_argument("--match", help="only blocks whose command contains this text")
    parser.add_argument("--list", action="store_true", help="print the blocks; run nothing")
    parser.add_argument(
        "--config-keys", action="store_true", help="print the config key table and exit"
    )
    args = parser.parse_args(argv)
    if args.config_keys:
        sys.stdout.write(config_keys_markdown())
        return 0
    try:
        for path in args.files or doc_files():
            text = path.read_text(encoding="utf-8")
            if args.list:
                for block in find_blocks(text, str(path)):
                    print(f"{path}:{block.begin_line + 1}: {block.command}")
                continue
            new, count = refresh_text(text, str(path), args.match)
            if count and new != text:
                tmp = path.with_suffix(path.suffix + ".tmp")
                tmp.write_text(new, encoding="utf-8")
                tmp.replace(path)
            if count:
                print(f"{path}: {count} block(s) rerun{'' if new != text else ', unchanged'}")
    except MarkerError as exc:
        print(f"refresh_docs: {exc}", file=sys.stderr)
        return 2
    except CommandError as exc:
        print(f"refresh_docs: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
