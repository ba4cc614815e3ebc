"""The YAML reader of user files refuses duplicate keys and merge keys, naming where."""

from __future__ import annotations

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from seatctl.config.strict_yaml import DuplicateKeyError, MergeKeyError, parse_yaml


def test_duplicate_top_level_block_names_the_key_and_both_lines() -> None:
    text = "watchdog:\n  i_max_a: 1.0\nplant:\n  mass_kg: 60\nwatchdog:\n  stale_ticks: 5\n"
    with pytest.raises(DuplicateKeyError) as info:
        parse_yaml(text)
    assert info.value.key_path == "watchdog"
    assert (info.value.first_line, info.value.second_line) == (1, 5)
    assert str(info.value) == "watchdog: duplicate key (lines 1 and 5)"


def test_duplicate_deep_key_is_named_by_its_dotted_path() -> None:
    text = "plant:\n  damper:\n    b1: 100\n    k1: 3\n    b1: 200\n"
    with pytest.raises(DuplicateKeyError, match=r"^plant\.damper\.b1: .*lines 3 and 5"):
        parse_yaml(text)


def test_duplicate_in_a_flow_mapping_gives_the_columns() -> None:
    with pytest.raises(DuplicateKeyError, match=r"plant\.damper\.b1: .*line 1, columns 18 and 25"):
        parse_yaml("plant: {damper: {b1: 1, b1: 2}}")


def test_duplicate_inside_a_list_item_names_the_index() -> None:
    text = "controllers:\n  - name: abc\n  - name: abcc\n    name: passive\n"
    with pytest.raises(DuplicateKeyError, match=r"^controllers\[1\]\.name: .*lines 3 and 4"):
        parse_yaml(text)


@pytest.mark.parametrize(
    ("first", "second"), [("1", "0x1"), ("1", "1.0"), ("'a'", "a"), ("true", "yes")]
)
def test_keys_equal_once_read_are_duplicates(first: str, second: str) -> None:
    # Two spellings of one value become one dict key; the earlier value would be lost.
    with pytest.raises(DuplicateKeyError):
        parse_yaml(f"{first}: x\n{second}: y\n")


def test_merge_keys_are_refused_with_their_line() -> None:
    text = "base: &b {i_max_a: 1.0}\nwatchdog:\n  <<: *b\n  i_max_a: 2.0\n"
    with pytest.raises(MergeKeyError) as info:
        parse_yaml(text)
    assert info.value.key_path == "watchdog.<<"
    assert info.value.line == 3


def test_aliases_as_plain_values_stay_allowed() -> None:
    data = parse_yaml("controller:\n  k1: &gain 25.0\n  k2: *gain\n")
    assert data == {"controller": {"k1": 25.0, "k2": 25.0}}


def test_an_exponential_alias_chain_is_walked_once() -> None:
    # Each level refers to the previous one ten times: 10**12 paths, 13 nodes.
    lines = ["a0: &a0 {k: 1}"]
    for i in range(1, 13):
        refs = ", ".join(f"k{j}: *a{i - 1}" for j in range(10))
        lines.append(f"a{i}: &a{i} {{{refs}}}")
    data = parse_yaml("\n".join(lines) + "\n")
    assert data["a12"]["k0"]["k9"] is data["a12"]["k5"]["k1"]


def test_unhashable_keys_keep_pyyaml_s_error() -> None:
    with pytest.raises(yaml.YAMLError, match="unhashable"):
        parse_yaml("? [1, 2]\n: x\n")


_keys = st.text(alphabet="abcdefghij_", min_size=1, max_size=6)
_scalars = st.one_of(st.integers(-1000, 1000), st.booleans(), _keys)
_docs = st.recursive(
    st.dictionaries(_keys, _scalars, max_size=4),
    lambda children: st.dictionaries(_keys, st.one_of(_scalars, children), max_size=4),
    max_leaves=20,
)


@given(_docs)
def test_a_document_without_duplicates_reads_as_safe_load_reads_it(doc: dict[str, object]) -> None:
    for style in (False, True):
        text = yaml.safe_dump(doc, default_flow_style=style)
        assert parse_yaml(text) == yaml.safe_load(text)
