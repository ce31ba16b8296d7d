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
