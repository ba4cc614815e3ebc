"""The compiled-kernel cache is keyed on files that exist (a moved kernel must not drop out)."""

from __future__ import annotations

from seatctl.kernels import jit


def test_every_kernel_source_keying_the_cache_exists() -> None:
    missing = [name for name in jit._KERNEL_SOURCES if not (jit._PACKAGE / name).is_file()]
    assert missing == []


def test_the_kernel_modules_that_inline_each_other_all_key_the_cache() -> None:
    # Every module of the kernels package that compiles a kernel can be inlined by the
    # tick or the simulation, so each must change the cache folder when it changes.
    compiled = sorted(
        str(path.relative_to(jit._PACKAGE))
        for path in jit._PACKAGE.rglob("*.py")
        if "@kernel" in path.read_text(encoding="utf-8")
    )
    assert set(compiled) <= set(jit._KERNEL_SOURCES)
