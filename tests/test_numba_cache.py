"""numba's disk cache follows the whole package (hydro_env/_numba_cache.py)."""
from hydro_env import _numba_cache as NC
from hydro_env.plant import kernel as K


def test_compiled_functions_are_keyed_on_the_package_sources():
    locator = K.advance_frames._cache._impl._locator
    assert type(locator).__name__.startswith("PackageStamped")
    assert locator.get_source_stamp()[0] == NC.package_stamp() == NC.sources_hash(NC._PKG_DIR)


def test_an_edit_anywhere_in_the_package_changes_the_stamp(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "a.py").write_text("X = 1\n")
    (tmp_path / "sub" / "layout.py").write_text("N = 13\n")
    before = NC.sources_hash(str(tmp_path))
    assert NC.sources_hash(str(tmp_path)) == before  # deterministic
    (tmp_path / "sub" / "layout.py").write_text("N = 23\n")
    assert NC.sources_hash(str(tmp_path)) != before
    (tmp_path / "sub" / "layout.py").write_text("N = 13\n")
    (tmp_path / "sub" / "__pycache__").mkdir()
    (tmp_path / "sub" / "__pycache__" / "junk.py").write_text("ignored\n")
    assert NC.sources_hash(str(tmp_path)) == before  # caches are not sources


def test_install_is_idempotent():
    from numba.core import caching
    n = len(caching.CacheImpl._locator_classes)
    NC.install()
    assert len(caching.CacheImpl._locator_classes) == n
