"""numba's cached kernels are dropped when any kernel source changes (model_kernel)."""

from __future__ import annotations

from pathlib import Path

from onboard.model_kernel import KERNEL_SOURCES, drop_stale_kernel_caches


def a_tree(root: Path) -> list[Path]:
    caches = []
    for name in KERNEL_SOURCES:
        source = root / name
        source.parent.mkdir(parents=True, exist_ok=True)
        source.write_text(f"# {name}\n")
        cache = source.parent / "__pycache__" / f"{source.stem}.step-10.py311.nbi"
        cache.parent.mkdir(exist_ok=True)
        caches.append(cache)
    return caches


def test_unchanged_sources_keep_their_caches_and_a_changed_one_drops_all(tmp_path: Path) -> None:
    caches = a_tree(tmp_path)
    drop_stale_kernel_caches(tmp_path)  # the first start records the sources
    for cache in caches:
        cache.write_bytes(b"compiled")
    drop_stale_kernel_caches(tmp_path)
    assert all(cache.exists() for cache in caches)
    # given the model's kernel edited: every kernel that inlines it may be stale
    (tmp_path / "model_kernel.py").write_text("# edited\n")
    drop_stale_kernel_caches(tmp_path)
    assert not any(cache.exists() for cache in caches)


def test_a_read_only_or_missing_tree_is_left_alone(tmp_path: Path) -> None:
    drop_stale_kernel_caches(tmp_path / "absent")  # no sources: nothing raised
    assert not (tmp_path / "absent").exists()
