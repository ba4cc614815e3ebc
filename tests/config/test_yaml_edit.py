"""The one comment-keeping YAML editor (seatctl.yaml_edit)."""

from __future__ import annotations

import difflib
import os
import stat
from pathlib import Path

import pytest
import yaml

from seatctl.config import load_config, packaged_file
from seatctl.config.yaml_edit import edit_yaml_file, edit_yaml_text, write_text_atomically
from seatctl.errors import UsageError

SHIPPED = ("paper.yaml", "rig-udp.yaml", "rig-can.yaml", "rig-serial.yaml")


@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_config_changes_only_on_the_edited_lines(name: str) -> None:
    text = packaged_file(name).read_text(encoding="utf-8")
    edited = edit_yaml_text(text, {"controller.k1": 12.5, "plant.damper.b2": 999.5}, where=name)
    old, new = text.splitlines(), edited.splitlines()
    for op, i1, i2, _j1, _j2 in difflib.SequenceMatcher(a=old, b=new, autojunk=False).get_opcodes():
        if op in ("replace", "delete"):
            # Only the edited keys' own lines may differ; everything else is kept or added to.
            assert all(line.lstrip().startswith(("k1:", "b2:")) for line in old[i1:i2])
    expected = yaml.safe_load(text)
    expected.setdefault("controller", {})["k1"] = 12.5
    expected.setdefault("plant", {}).setdefault("damper", {})["b2"] = 999.5
    assert yaml.safe_load(edited) == expected


def test_comments_order_and_other_values_survive() -> None:
    text = (
        "# head comment\n"
        "watchdog:\n"
        "  i_max_a: 1.5      # lab limit\n"
        "plant:\n"
        "  mass_kg: 70   # driver\n"
        "  damper:\n"
        "    k1: 400     # fitted 2024\n"
        "\n"
        "# the law\n"
        "controller:\n"
        "  name: abcc\n"
    )
    edited = edit_yaml_text(text, {"plant.damper.k1": 410.0}, where="t.yaml")
    assert edited == text.replace("k1: 400     #", "k1: 410.0   #")


def test_missing_sections_and_keys_are_added_before_the_next_section_comment() -> None:
    text = "controller:\n  name: abcc\n\n# the seat\nplant:\n  mass_kg: 70\n"
    edited = edit_yaml_text(
        text, {"controller.k2": 11.0, "watchdog.i_max_a": 1.0}, where="t.yaml", added_comment="x"
    )
    assert edited.index("k2: 11.0") < edited.index("# the seat")
    assert edited.endswith("watchdog:\n  i_max_a: 1.0  # x\n")
    assert yaml.safe_load(edited) == {
        "controller": {"name": "abcc", "k2": 11.0},
        "plant": {"mass_kg": 70},
        "watchdog": {"i_max_a": 1.0},
    }


def test_flow_style_and_anchors_are_kept() -> None:
    text = "gain: &g 12.0\ncontroller: {name: abcc, k1: *g, k2: *g}\nplant: {mass_kg: 70}\n"
    edited = edit_yaml_text(text, {"controller.k1": 15.0}, where="t.yaml")
    assert (
        edited
        == "gain: &g 12.0\ncontroller: {name: abcc, k1: 15.0, k2: *g}\nplant: {mass_kg: 70}\n"
    )


def test_four_space_files_and_sequences_keep_their_indentation() -> None:
    text = "controller:\n    name: abcc\nlist:\n  - 1\n  - 2\nplant:\n    mass_kg: 70\n"
    edited = edit_yaml_text(text, {"plant.mass_kg": 80.0}, where="t.yaml")
    assert edited == text.replace("mass_kg: 70", "mass_kg: 80.0")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("a:\n  b: 1\nc:\n    d: 2\n", r"t\.yaml: cannot edit this file"),
        ("controller:\n  k1: 1\ncontroller:\n  k1: 2\n", r"controller: duplicate key"),
        ("- 1\n- 2\n", r"t\.yaml must hold a mapping"),
        ("controller: abcc\n", r"t\.yaml: controller is not a mapping"),
        ("a: [1,\n", r"t\.yaml is not valid YAML"),
    ],
)
def test_what_cannot_be_edited_faithfully_is_refused_naming_the_file(
    text: str, message: str
) -> None:
    with pytest.raises(UsageError, match=message):
        edit_yaml_text(text, {"controller.k1": 3.0}, where="t.yaml")


def test_file_edit_is_atomic_and_keeps_the_mode(tmp_path: Path) -> None:
    target = tmp_path / "rig.yaml"
    target.write_text("controller:\n  k1: 10  # mine\n", encoding="utf-8")
    os.chmod(target, 0o640)
    edit_yaml_file(target, {"controller.k1": 20.0}, header="# tuned\n", check=load_config)
    assert target.read_text(encoding="utf-8") == "# tuned\ncontroller:\n  k1: 20.0 # mine\n"
    assert stat.S_IMODE(target.stat().st_mode) == 0o640
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rig.yaml"]  # no temp file left


def test_a_failed_check_leaves_the_target_whole(tmp_path: Path) -> None:
    target = tmp_path / "rig.yaml"
    target.write_text("controller:\n  k1: 10\n", encoding="utf-8")
    with pytest.raises(Exception, match=r"controller\.k1"):
        # k1 = 0 is outside the schema's range: the loader refuses the temporary file.
        edit_yaml_file(target, {"controller.k1": 0.0}, check=load_config)
    assert target.read_text(encoding="utf-8") == "controller:\n  k1: 10\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rig.yaml"]


def test_unwritable_target_is_named(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="nowhere"):
        write_text_atomically(tmp_path / "nowhere" / "x.yaml", "a: 1\n")
