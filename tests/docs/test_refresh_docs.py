"""tools/refresh_docs.py: the marker format parses and a block is rewritten by its command."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TOOL = ROOT / "tools" / "refresh_docs.py"
SEATCTL = Path(sys.executable).parent / "seatctl"


def run_tool(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(TOOL), *args], capture_output=True, text=True, check=False
    )


def help_text(command: str) -> str:
    """What the command prints for --help at the tool's fixed width, run independently."""
    env = {**os.environ, "COLUMNS": "100"}
    proc = subprocess.run(
        [str(SEATCTL), command, "--help"], capture_output=True, text=True, env=env, check=True
    )
    return proc.stdout.rstrip("\n")


def test_a_stale_block_is_rewritten_and_the_rest_of_the_page_is_kept(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    before = "# Title\n\nText before.\n\n"
    after = "\nText after.\n"
    page.write_text(
        before
        + "<!-- BEGIN generated: seatctl excitation --help -->\n```text\nstale\n```\n"
        + "<!-- END generated -->\n"
        + after,
        encoding="utf-8",
    )
    proc = run_tool(str(page))
    assert proc.returncode == 0, proc.stderr
    expected = (
        before
        + "<!-- BEGIN generated: seatctl excitation --help -->\n```text\n"
        + help_text("excitation")
        + "\n```\n<!-- END generated -->\n"
        + after
    )
    assert page.read_text(encoding="utf-8") == expected


def test_markdown_output_from_a_written_file_nests_its_headings(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    command = "python -c \"open('{out}/r.md','w').write('# Report\\n\\n| a |\\n')\" => r.md"
    page.write_text(f"<!-- BEGIN generated: {command} -->\nold\n<!-- END generated -->\n")
    assert run_tool(str(page)).returncode == 0
    body = page.read_text().splitlines()[1:-1]
    assert body == ["### Report", "", "| a |"]


def test_an_unclosed_marker_is_refused_naming_the_file_and_line(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    text = "a\n<!-- BEGIN generated: seatctl --version -->\nb\n"
    page.write_text(text)
    proc = run_tool(str(page))
    assert proc.returncode == 2
    assert f"{page}:2" in proc.stderr and "never closed" in proc.stderr
    assert page.read_text() == text


def test_a_failing_command_leaves_the_page_as_it_was(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    text = (
        "<!-- BEGIN generated: seatctl simulate --set no.such=1 -->\nold\n<!-- END generated -->\n"
    )
    page.write_text(text)
    proc = run_tool(str(page))
    assert proc.returncode == 1
    assert "no.such" in proc.stderr
    assert page.read_text() == text


def test_the_repository_pages_parse_and_hold_generated_blocks() -> None:
    proc = run_tool("--list")
    assert proc.returncode == 0, proc.stderr
    commands = proc.stdout.splitlines()
    assert any("seatctl compare" in line for line in commands)
    assert any("--config-keys" in line for line in commands)


def test_the_config_key_table_lists_every_key_with_its_default() -> None:
    sys.path.insert(0, str(ROOT))
    from seatctl.config import Config, flatten

    table = run_tool("--config-keys").stdout
    for key, value in flatten(Config()).items():
        row = next(line for line in table.splitlines() if line.startswith(f"| `{key}` |"))
        if not isinstance(value, str):
            assert row.split("|")[2].strip() == str(value), key
