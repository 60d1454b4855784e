"""The malloc settings of the outer step: applied on glibc, and only once."""

from __future__ import annotations

import platform

import pytest

from pdts.metarl import memory


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's mallopt only")
def test_keep_freed_memory_applies_on_glibc_and_is_idempotent():
    assert memory.keep_freed_memory() is True
    assert memory.keep_freed_memory() is True
