import warnings

import pytest


@pytest.fixture(scope="session")
def paper_case():
    import mms
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return mms.load("cjg-two-squares")


@pytest.fixture(scope="session")
def viscous_case():
    import mms
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return mms.load("cjg-two-squares-viscous")


@pytest.fixture(autouse=True, scope="session")
def _private_mms_cache(tmp_path_factory):
    """The suite's derivation cache is a temporary directory, not the user's
    ``~/.cache/skporo`` (subprocesses inherit it through the environment)."""
    mp = pytest.MonkeyPatch()
    mp.setenv("SKPORO_CACHE_DIR", str(tmp_path_factory.mktemp("mms-cache")))
    yield
    mp.undo()
