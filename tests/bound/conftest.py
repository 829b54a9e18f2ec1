from tests.photometry.typecheck import install

install()
